"""Derived settings: placed by the physics (double the inertia, the attitude loop's response stays where
it was placed), read from the MJCF where it overrides a rule, refused in one line where bad."""

from __future__ import annotations

import re

import numpy as np
import pytest
from scaled_quad import quad_xml

from mjlearn.cli import main
from mjlearn.controllers.pid import PIDConfig, PIDController
from mjlearn.errors import RobotSpecError
from mjlearn.experiments.config import RunConfig
from mjlearn.robots import load_robot
from mjlearn.robots.settings import READ, robot_settings
from mjlearn.robots.state import STATE_NAMES
from mjlearn.sim.linearize import hover_linearization

ROLL = STATE_NAMES.index("roll")
INERTIA = 'diaginertia="2e-3 2e-3 4e-3"'


def _quad(tmp_path, name: str, *, inertia: str = INERTIA, custom: str = "") -> object:
    """The test quad, with another inertia and extra `<custom>` elements (or none: custom=None)."""
    xml = quad_xml().replace(INERTIA, inertia)
    if custom is None:
        xml = re.sub(r"<custom>.*?</custom>", "", xml, flags=re.S)
    else:
        xml = xml.replace("</custom>", f"{custom}\n  </custom>")
    path = tmp_path / f"{name}.xml"
    path.write_text(xml)
    return load_robot(path)


def _roll_response(robot, steps: int = 120, config: PIDConfig = PIDConfig()) -> np.ndarray:
    """Roll over `steps` control steps of the PID closing the loop on MuJoCo's hover linearisation,
    from a 0.01 rad roll: the attitude loop's response as placed (unsaturated, so linear)."""
    lin = hover_linearization(robot)
    pid = PIDController(robot, target=lin.state[:3], config=config, observation_key="state")
    x = np.zeros(12)
    x[ROLL] = 0.01
    roll = []
    for _ in range(steps):
        thrust = pid.act({"state": lin.state + x})
        assert np.all(thrust > robot.ctrl_low) and np.all(thrust < robot.ctrl_high)  # linear
        x = lin.A @ x + lin.B @ (thrust - lin.action)
        roll.append(x[ROLL])
    return np.array(roll)


def test_doubling_the_inertia_doubles_the_gains_and_keeps_the_attitude_response(tmp_path):
    robot = _quad(tmp_path, "quad")
    heavy = _quad(tmp_path, "heavy", inertia='diaginertia="4e-3 4e-3 8e-3"')
    placed, doubled = _roll_response(robot), _roll_response(heavy)
    assert np.abs(placed[-10:]).max() < 0.01 * 0.05  # the loop settles: this response means something
    # Each linearisation is centred differences of step 1e-6, exact to ~EPS / 1e-6 = 2e-10 relative;
    # a contracting loop keeps that far below 1e-7 of the 0.01 rad start.
    np.testing.assert_allclose(doubled, placed, rtol=0, atol=1e-9)
    gains = PIDController(robot).gains["roll"]
    assert PIDController(heavy).gains["roll"].kp == pytest.approx(2 * gains.kp, rel=1e-12)
    # the same response is not what any gains give: the light quad's gains on the heavy one lag behind
    copied = _roll_response(heavy, config=PIDConfig(gains=(("roll", gains),)))
    assert np.abs(copied - placed).max() > 1e-4


def test_a_robot_without_a_custom_section_gets_every_setting_derived(tmp_path):
    robot = _quad(tmp_path, "bare", custom=None)
    settings = robot_settings(robot)
    assert settings.entries and all(entry.derived for entry in settings.entries)
    assert settings["mpc_horizon"] >= 1 and settings["offset_free"] and settings["terminal_cost"]


def test_the_shipped_crazyflie_flies_only_derived_settings():
    """The Crazyflie's own file sets its task (exploration sigma among it), not one of the stack's settings."""
    settings = robot_settings(load_robot("crazyflie"))
    assert [s.name for s in settings.entries if not s.derived] == ["exploration_sigma"]


def test_mjlearn_robots_reports_custom_overrides_as_read(tmp_path, capsys):
    custom = (
        '<numeric name="mpc_horizon" data="12"/><numeric name="lqr_guide" data="0"/>'
        '<numeric name="iterations_mlp" data="3"/><text name="mpc_planner" data="cem"/>'
    )
    robot = _quad(tmp_path, "custom_quad", custom=custom)
    settings = robot_settings(robot)
    assert (settings["mpc_horizon"], settings["lqr_guide"], settings["mpc_planner"]) == (12, False, "cem")
    assert settings.iterations("mlp") == 3 and settings.iterations("lstsq") == 0
    assert main(["robots", str(robot.xml_path)]) == 0
    printed = capsys.readouterr().out.split("custom_quad:", 1)[1]
    for name, value in (("mpc_horizon", "12 steps"), ("lqr_guide", "false"), ("mpc_planner", "cem")):
        assert re.search(rf"^\s+{name}\s+{value}\s+{re.escape(READ)}$", printed, flags=re.M), name
    assert re.search(r"^\s+mpc_samples\s+\d+\s+derived \(", printed, flags=re.M)


@pytest.mark.parametrize(
    ("custom", "message"),
    [
        (
            '<numeric name="mpc_horizon" data="2.5"/>',
            "<numeric name='mpc_horizon'> must be a whole number >= 1",
        ),
        ('<numeric name="offset_free" data="2"/>', "<numeric name='offset_free'> must be 0 (off) or 1 (on)"),
        ('<numeric name="planner_correlation" data="1"/>', "must lie in [0, 1)"),
        ('<numeric name="mpc_planner" data="1"/>', "<numeric name='mpc_planner'> is a name"),
        ('<text name="mpc_samples" data="many"/>', "<text name='mpc_samples'> is a number"),
        ('<numeric name="mpc_sigma" data="1 2"/>', "needs one finite value"),
    ],
)
def test_a_bad_override_is_refused_in_one_line_naming_key_and_file(tmp_path, capsys, custom, message):
    robot = _quad(tmp_path, "bad_quad", custom=custom)
    with pytest.raises(RobotSpecError, match=re.escape(message)) as error:
        robot_settings(robot)
    assert "bad_quad.xml" in str(error.value)
    assert main(["robots", str(robot.xml_path)]) == 2
    assert message in capsys.readouterr().err


def test_a_run_resolves_its_defaults_from_the_robots_settings(tmp_path):
    """What the file overrides reaches the resolved run, the rest is derived; flags still win."""
    custom = (
        '<numeric name="explore_steps" data="40"/><numeric name="explore_transitions" data="400"/>'
        '<text name="mpc_planner" data="cem"/><numeric name="mpc_horizon" data="12"/>'
        '<numeric name="lqr_guide" data="0"/><numeric name="iterations_lstsq" data="2"/>'
    )
    robot = _quad(tmp_path, "run_quad", custom=custom)
    settings = robot_settings(robot)
    run = RunConfig(robot=str(robot.xml_path), model="lstsq", video=False).resolve()
    assert (run.explore_steps, run.explore_episodes, run.planner, run.iterations) == (40, 10, "cem", 2)
    assert dict(run.planner_options) == {
        "samples": settings["mpc_samples"],
        "horizon": 12,
        "sigma": settings["mpc_sigma"],
    }
    assert run.offset_free and run.terminal_cost and not run.lqr_guide
    labelling = RunConfig(robot=str(robot.xml_path), model="mlp", controller="distill", video=False).resolve()
    assert (
        labelling.planner == settings["planner"] and not labelling.terminal_cost and labelling.iterations == 0
    )
    flagged = RunConfig(robot=str(robot.xml_path), model="lstsq", planner="mppi", lqr_guide=True, video=False)
    assert flagged.resolve().planner == "mppi" and flagged.resolve().lqr_guide
