"""Property tests of the parsers of user files: random TOML configs to `run`'s config reader, random
CSV logs to the lambert-sas importer. The only outcomes allowed are success or a documented error
(an MjlearnError in one line, exit 2, 3 or 4); an imported dataset is finite and reads back."""

from __future__ import annotations

import contextlib
import csv
import datetime
import io
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lambert_logs import header

from mjlearn.cli import build_parser, main
from mjlearn.cli.args import config_keys
from mjlearn.data import Dataset
from mjlearn.data.importers import import_log
from mjlearn.data.lambert_sas import pwm_map
from mjlearn.data.log_import import ImportOptions
from mjlearn.errors import ConfigError, LogFileError

SETTINGS = settings(
    max_examples=120, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow]
)


# -- configs ------------------------------------------------------------------------------------------
RUN = next(a for a in build_parser()._actions if a.dest == "command").choices["run"]
FLAGS = config_keys(RUN)  # every key of `run`'s config files, and the flag it sets
HOSTILE = ["crazyflie", "ionocraft", "mlp", "oracle", "random", "hover", "fly-out", "1e308", "nan", "x=1"]
SCALARS = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.integers(min_value=-3, max_value=300),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 1e308, -1e308, 0.5, 1.0]),
    st.text(max_size=12),
    st.sampled_from(HOSTILE),
    st.dates(),
    st.times(),
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: (
        st.lists(inner, max_size=4)
        | st.dictionaries(
            st.sampled_from(["samples", "horizon", "epochs", "hidden", "lr", "zz"]), inner, max_size=3
        )
    ),
    max_leaves=8,
)


def plausible(action) -> st.SearchStrategy:
    """Values of the kind the flag takes, often in its range: they reach past the type checks."""
    if action.choices is not None:
        return st.sampled_from(sorted(action.choices))
    if action.type is int:
        return st.integers(min_value=-2, max_value=400) | st.sampled_from([10**12, 2**63])
    if action.type is float:
        return st.floats(min_value=-1.0, max_value=50.0) | st.sampled_from(
            [1e308, 1e-300, math.nan, math.inf]
        )
    if action.nargs == 0:  # true/false flags
        return st.booleans()
    if action.dest.endswith("_option"):
        numbers = st.integers(min_value=-1, max_value=10**9) | st.floats(allow_nan=True)
        return st.dictionaries(
            st.sampled_from(["samples", "horizon", "epochs", "hidden", "lr", "zz"]), numbers
        )
    return st.sampled_from(HOSTILE)


@st.composite
def configs(draw) -> dict:
    """A config table: keys of `run` in either spelling (one in ten unknown), values mostly plausible."""
    table = {}
    for _ in range(draw(st.integers(min_value=0, max_value=6))):
        if draw(st.integers(min_value=0, max_value=9)) == 0:
            table[draw(st.text(min_size=1, max_size=6))] = draw(VALUES)
            continue
        key = draw(st.sampled_from(sorted(FLAGS)))
        value = draw(VALUES if draw(st.integers(min_value=0, max_value=4)) == 0 else plausible(FLAGS[key]))
        table[key.replace("-", "_") if draw(st.booleans()) else key] = value
    return table


def _string(text: str) -> str:
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")  # TOML escapes DEL too


def toml(value) -> str:
    """A TOML literal of `value` (strings in JSON's escapes, which TOML's basic strings share)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return (
            repr(value) if math.isfinite(value) else {"nan": "nan", "inf": "inf", "-inf": "-inf"}[str(value)]
        )
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, datetime.date | datetime.time):
        return value.isoformat()
    if isinstance(value, list):
        return "[" + ", ".join(toml(v) for v in value) + "]"
    return "{" + ", ".join(f"{_string(k)} = {toml(v)}" for k, v in value.items()) + "}"


@SETTINGS
@given(configs(), st.sampled_from([b""] * 5 + [b"\xff", b"[[[", b"\x00"]))
def test_random_configs_are_read_or_refused_in_one_line(tmp_path_factory, table, garbage):
    path = tmp_path_factory.getbasetemp() / "property.toml"
    text = "".join(f"{_string(key)} = {toml(value)}\n" for key, value in table.items())
    path.write_bytes(garbage + text.encode())
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["run", "--config", str(path), "--print-config"])
    assert code in (0, 2, 3, 4), err.getvalue()
    assert "Traceback" not in err.getvalue()
    if code == 0:
        json.loads(out.getvalue())  # the resolved config, as strict JSON
    else:
        assert err.getvalue().splitlines()[-1].startswith("mjlearn run: error: "), err.getvalue()


# -- logs ---------------------------------------------------------------------------------------------
COLUMNS = header()
CELLS = st.sampled_from(["", "nan", "inf", "-inf", "1e308", "-1e308", "1e309", "abc", "0", "-1", "1e-320"])


def _valid_rows(n: int, rng: np.random.Generator) -> list[list[str]]:
    """A lambert-sas log of `n` chained rows with plausible values (one flight, 20 ms steps)."""
    low, high = pwm_map("crazyflie").low, pwm_map("crazyflie").high
    states = rng.normal(0.0, 5.0, (n + 1, 9)) + np.array([0, 0, 0, 0, 0, 0, 0, 0, 9.8])
    rows = []
    for i in range(n):
        row = dict.fromkeys(COLUMNS, "0")
        row[""] = str(100 + i)
        for j, name in enumerate(c for c in COLUMNS if c.endswith("_0tx")):
            now, nxt = float(states[i, j]), float(states[i + 1, j])
            row[name], row[name.replace("_0tx", "_1fx").replace("linyz", "linaz")] = repr(now), repr(nxt)
            row[name.replace("_0tx", "_0dx")] = repr(nxt - now)
        for m in range(1, 5):
            row[f"m{m}pwm_0tu"] = repr(float(rng.uniform(low, high)))
        row.update({"timesteps": "20", "flight times": str(20 * i), "vbat": repr(3900.0 + i)})
        rows.append([row[c] for c in COLUMNS])
    return rows


@st.composite
def logs(draw) -> bytes:
    rows = _valid_rows(draw(st.integers(1, 10)), np.random.default_rng(draw(st.integers(0, 2**32 - 1))))
    names = list(COLUMNS)
    for _ in range(draw(st.integers(0, 8))):  # hostile cells anywhere
        row, column = draw(st.integers(0, len(rows) - 1)), draw(st.integers(0, len(names) - 1))
        rows[row][column] = draw(CELLS | st.floats().map(repr))
    if draw(st.booleans()):  # a column lost, repeated or renamed
        column = draw(st.integers(0, len(names) - 1))
        how = draw(st.sampled_from(["drop", "repeat", "rename"]))
        if how == "drop":
            names.pop(column)
            rows = [r[:column] + r[column + 1 :] for r in rows]
        else:
            names[column] = names[(column + 1) % len(names)] if how == "repeat" else "renamed"
    text = io.StringIO()
    csv.writer(text).writerows([names, *rows])
    data = text.getvalue().encode()
    if draw(st.booleans()):  # bytes that are not UTF-8, a NUL or a stray quote inserted, or the end cut
        at = draw(st.integers(0, len(data)))
        extra = draw(st.sampled_from([b"\xff\xfe", b"\x00", b'"', b"\r", None]))
        data = data[:at] if extra is None else data[:at] + extra + data[at:]
    return data


@SETTINGS
@given(
    logs(),
    st.builds(
        ImportOptions,
        accel_units=st.sampled_from([None, "g", "m/s2"]),
        bad_rows=st.sampled_from(["skip", "error"]),
        dt=st.sampled_from([None, 0.02, 1e-300, 1e300]),
    ),
)
def test_random_logs_are_imported_finite_or_refused(tmp_path_factory, data, options):
    path = tmp_path_factory.getbasetemp() / "property.csv"
    path.write_bytes(data)
    try:
        dataset, report = import_log(path, "lambert-sas", options)
    except (LogFileError, ConfigError):
        return
    for values in (dataset.states, dataset.observations, dataset.actions, dataset.channels):
        assert np.isfinite(values).all()
    assert report.transitions == dataset.n_transitions and report.summary()
    saved = dataset.save(path.with_suffix(".npz"))
    assert Dataset.load(saved).n_transitions == dataset.n_transitions


@pytest.mark.parametrize("units", ["g", "m/s2"])
def test_the_log_strategy_reaches_a_successful_import(tmp_path, units):
    """The property test above is only worth its examples if valid logs import: the base log does."""
    text = io.StringIO()
    csv.writer(text).writerows([COLUMNS, *_valid_rows(6, np.random.default_rng(0))])
    (tmp_path / "ok.csv").write_text(text.getvalue())
    dataset, _ = import_log(tmp_path / "ok.csv", "lambert-sas", ImportOptions(accel_units=units))
    assert dataset.n_transitions == 6
