"""Property: random numbers in the MJCF fields a robot is derived from (mass, inertia, ctrlrange, gear,
timestep; NaN, inf, huge, negative and zero among them) give either a robot whose derived numbers are
all finite, or a RobotSpecError: never another exception, never a robot holding NaN."""

from __future__ import annotations

import itertools
import math
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mjlearn.errors import RobotSpecError
from mjlearn.robots import MODELS_XML, load_robot

GOOD = (MODELS_XML / "crazyflie.xml").read_text()
# field -> (its shipped numbers, where it is written: the first match, or for every actuator all)
FIELDS = {
    "mass": ((0.027,), r'(?<= )mass="0\.027"'),
    "diaginertia": ((1.4e-5, 1.4e-5, 2.17e-5), r'diaginertia="[^"]*"'),
    "ctrlrange": ((0.0, 0.149), r'ctrlrange="[^"]*"'),
    "gear": ((0.0, 0.0, 1.0, 0.0, 0.0, -0.0251), r'gear="[^"]*"'),
    "timestep": ((0.002,), r'timestep="[^"]*"'),
}
SPECIAL = [math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, 1e-300, 1e300, -1e300, 1e10, 1e11, 5e-324]
numbers = st.one_of(
    st.sampled_from(SPECIAL),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(1e-4, 1.0),  # plausible sizes: some robots load, and their numbers are checked too
)
_names = itertools.count()  # robots are cached by path: every example its own file


@st.composite
def edits(draw) -> dict[str, list[float]]:
    """Some fields, each with all its numbers new, one of the shipped ones replaced, or the shipped
    ones scaled (for ctrlrange and gear: of one actuator, or of all four)."""
    chosen = draw(st.lists(st.sampled_from(sorted(FIELDS)), min_size=1, max_size=3, unique=True))
    changes = {}
    for name in chosen:
        values = list(FIELDS[name][0])
        how = draw(st.sampled_from(["all new", "one new", "scaled"]))
        if how == "all new":
            values = draw(st.lists(numbers, min_size=len(values), max_size=len(values)))
        elif how == "one new":
            values[draw(st.integers(0, len(values) - 1))] = draw(numbers)
        else:  # a robot much like the shipped one: mostly loads
            values = [v * draw(st.floats(0.5, 2.0)) for v in values]
        changes[name] = values
    return changes


def _attribute(name: str, values) -> str:
    return f'{name}="{" ".join(repr(float(v)) for v in values)}"'


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    path = tmp_path_factory.mktemp("fuzz")
    (path / "common").mkdir()
    (path / "common" / "scene.xml").write_text((MODELS_XML / "common" / "scene.xml").read_text())
    return path


@settings(
    max_examples=150,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(edits(), st.booleans())
def test_random_mjcf_numbers_give_a_finite_robot_or_a_robot_spec_error(folder, changes, every_actuator):
    text = GOOD
    for name, values in changes.items():
        text, found = re.subn(
            FIELDS[name][1], _attribute(name, values), text, count=0 if every_actuator else 1
        )
        assert found, name
    path = folder / f"fuzz_{next(_names)}.xml"
    path.write_text(text)
    try:
        robot = load_robot(path)
    except RobotSpecError as error:
        assert str(error).startswith(("fuzz_", "MJCF file 'fuzz_")) and "\n" not in str(error)
        return
    derived = [robot.mass, robot.inertia, robot.physics_dt, robot.control_dt, robot.ctrl_low, robot.ctrl_high]
    derived += [robot.hover_thrust, robot.mixer, robot.size, *robot.params.values()]
    assert all(np.all(np.isfinite(value)) for value in derived), changes
    assert robot.mass > 0 and np.all(robot.inertia > 0) and robot.physics_dt > 0
