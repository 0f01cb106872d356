"""Models on imported (real-format) data: train, evaluate and compare-models, split by flight."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from lambert_logs import crazyflie_log
from model_data import one_torch_thread  # noqa: F401  (one torch thread: the cores are shared)

from mjlearn.calibration.shooting import Parameters
from mjlearn.calibration.twin import twin_spec, write_twin
from mjlearn.cli import main
from mjlearn.errors import ConfigError
from mjlearn.evaluation.statistics import wilson_interval
from mjlearn.experiments.collect import CollectConfig, collect
from mjlearn.experiments.model_comparison import ModelComparisonConfig, parse_specs, summarise
from mjlearn.robots import load_robot


@pytest.fixture(scope="module")
def imported(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("real")
    log = crazyflie_log(folder / "cf.csv", flights=10, steps=16, seed=3)
    out = folder / "real.npz"
    assert (
        main(["import", "--format", "lambert-sas", str(log), "--robot", "crazyflie", "--out", str(out)]) == 0
    )
    return out


@pytest.mark.parametrize(
    "model, options",
    [
        ("lstsq", []),
        ("physics", []),
        ("ensemble", ["--epochs", "3", "--model-option", "history=3"]),
        ("residual", ["--epochs", "3", "--model-option", "learner=mlp", "--channels", "vbat"]),
    ],
)
def test_train_and_evaluate_work_on_imported_data(imported, tmp_path, capsys, model, options):
    run = tmp_path / model
    assert main(["train", "--data", str(imported), "--model", model, "--out", str(run), *options]) == 0
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["robot"] == "crazyflie" and metrics["test"]["n"] > 0
    assert metrics["action_unit"] == "pwm" and sum(metrics["flights"].values()) == 10  # split by flight
    parts = metrics["flight_ids"]  # the log's own flight numbers: the test part can be rebuilt
    assert sorted(parts["train"] + parts["validation"] + parts["test"]) == list(range(10))
    assert [len(ids) for ids in parts.values()] == list(metrics["flights"].values())
    assert metrics["config"]["history"] == (3 if model == "ensemble" else 0)
    assert metrics["channels"] == (["vbat"] if model == "residual" else [])
    out = tmp_path / f"{model}-eval"
    assert (
        main(["evaluate", "--model", str(run), "--data", str(imported), "--out", str(out), "--horizon", "5"])
        == 0
    )
    kstep = json.loads((out / "kstep.json").read_text())
    assert kstep["kstep"]["horizon"] == 5 and (out / "kstep.png").stat().st_size > 0
    if model == "physics":  # the simulated log is the MJCF's own flying: physics explains it all
        assert kstep["one_step"]["mean_nmse"] < 1e-9
    capsys.readouterr()


def test_compare_models_writes_the_table_the_results_and_the_plot(imported, tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = [
        "compare-models",
        "--data",
        str(imported),
        "--models",
        "lstsq,physics,physics@calibrated,mlp",
        "--model-option",
        "calibrated:identify=thrust,roll_torque",
        "--model-option",
        "epochs=3",
        "--seeds",
        "2",
        "--horizon",
        "5",
        "--split",
        "0.5,0.2,0.3",
        "--out",
        str(out),
    ]
    assert main(argv) == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    results = json.loads((out / "results.json").read_text())
    assert [c["label"] for c in results["cells"]] == ["lstsq", "physics", "calibrated", "mlp", "mlp"]
    assert not any("error" in c for c in results["cells"])
    test_flights = results["data"]["test"]["flights"]
    assert test_flights == 3 and results["data"]["train"]["flights"] == 5
    rows = {r["name"]: r for r in results["rows"]}
    assert rows["mlp"]["seeds"] == 2 and rows["lstsq"]["vs_lstsq"] == 0.0
    assert rows["mlp"]["n"] == 2 and rows["mlp"]["success_rate"] == 1.0 and rows["mlp"]["failures"] == {}
    assert (rows["lstsq"]["n"], rows["lstsq"]["deterministic"]) == (1, True)  # fitted once, not 2 seeds
    assert rows["calibrated"]["model"] == "physics"
    assert rows["physics"]["one_step_mean"]["mean"] < 1e-9  # the simulated log: the simulator is exact
    assert set(rows["mlp"]["kstep"]) == {"1", "3"} and rows["mlp"]["kstep"]["3"]["mean"]["mean"] > 0
    explained = {s["name"]: s["explained"] for s in results["sim_to_real"]}
    assert set(explained) == {"physics", "calibrated"} and explained["physics"]["gx"] > 0.999999
    cell = next(c for c in results["cells"] if c["label"] == "calibrated")
    assert cell["fit"]["identified"]["thrust"] == pytest.approx(1.0, abs=1e-6)  # the MJCF's own thrust
    table = (out / "table.md").read_text()
    assert "| model | fits ok | 95 % CI | one-step rates (gyro) | one-step attitude |" in table
    assert "| 1-step mean | 3-step mean | NMSE > 1 from k |" in table
    assert "| mlp | 2/2 | 0.34-1.00 |" in table and "| lstsq | 1/1 | deterministic |" in table
    assert "Share of the real one-step change explained" in table
    assert table in printed and (out / "kstep.png").stat().st_size > 0
    _a_diverged_fit_counts_as_a_failure(results)


def _a_diverged_fit_counts_as_a_failure(results: dict) -> None:
    """One MLP fit's 5-step rollout made NaN, as a diverging model's does: it stays in n, as a failure,
    and the errors are those of the other fit alone (never an average with the broken one)."""
    config = ModelComparisonConfig(models=parse_specs(["lstsq", "mlp"], []), horizon=5, report_k=(5,))
    cells = [c for c in results["cells"] if c["label"] in ("lstsq", "mlp")]
    broken, kept = [c for c in cells if c["label"] == "mlp"]
    broken["kstep"]["rmse"]["gx"][4] = float("nan")
    rows = {r["name"]: r for r in summarise(cells, results["data"]["variables"], config)}
    mlp = rows["mlp"]
    assert (mlp["n"], mlp["success"], mlp["nonfinite"], mlp["failures"]) == (2, 1, 1, {"nonfinite": 1})
    assert mlp["one_step_mean"]["median"] == kept["one_step"]["mean_nmse"] and mlp["one_step_mean"]["n"] == 1
    assert mlp["success_ci95"] == pytest.approx(list(wilson_interval(1, 2)))


@pytest.mark.parametrize(
    "flags, gist",
    [
        (["--history", "0,0"], "argument --history: 0 is given twice in '0,0'"),
        (["--history", "0,3,00"], "argument --history: 0 is given twice"),
        (["--channels", "vbat,vbat"], "argument --channels: 'vbat' is given twice"),
        (["--models", "lstsq,mlp,lstsq"], "argument --models: 'lstsq' is given twice"),
    ],
)
def test_a_value_repeated_in_a_comma_list_is_refused(imported, tmp_path, capsys, flags, gist):
    out = tmp_path / "cmp"
    with pytest.raises(SystemExit) as exited:
        main(["compare-models", "--data", str(imported), "--out", str(out), *flags])
    err = capsys.readouterr().err.strip()
    assert exited.value.code == 2 and len(err.splitlines()) == 1 and gist in err, err
    assert not out.exists()
    with pytest.raises(ConfigError, match="--history: 0 is given twice"):  # the API refuses it too
        ModelComparisonConfig(models=parse_specs(["lstsq"], []), histories=(0, 0))


@pytest.mark.parametrize(
    "flags, gist",
    [
        (["--models", "lstsq,nosuch"], "unknown model 'nosuch'"),
        (["--models", "lstsq", "--model-option", "mlp:epochs=3"], "no model or label 'mlp' in --models"),
        (["--models", "lstsq,mlp@lstsq"], "model labels must be unique"),
        (["--models", "lstsq", "--split", "0.5,0.5"], "--split expects three fractions"),
        (["--models", "lstsq", "--channels", "rpm"], "takes channel(s) ['rpm'] as input"),
        (["--models", "lstsq,mlp@"], "expected NAME or NAME@LABEL, the label not empty"),
        (["--models", "lstsq", "--split", "0.5,0.5,0"], "--split needs test flights"),
        (["--models", "lstsq", "--model-option", "epochz=3"], "no model in this comparison has it"),
        (["--models", "lstsq", "--starts", "1"], "--starts must be a whole number >= 2"),
    ],
)
def test_compare_models_refuses_bad_options_before_fitting(imported, tmp_path, capsys, flags, gist):
    out = tmp_path / "cmp"
    code = main(["compare-models", "--data", str(imported), "--out", str(out), *flags])
    err = capsys.readouterr().err.strip()
    assert code in (2, 3) and len(err.splitlines()) == 1 and gist in err, err
    assert not (out / "results.json").exists()


def one_flight(folder: Path) -> Path:
    """An imported log of one flight: a single start point has its longest horizon ahead of it."""
    log = crazyflie_log(folder / "one.csv", flights=1, steps=16, seed=4)
    path = folder / "one.npz"
    assert (
        main(["import", "--format", "lambert-sas", str(log), "--robot", "crazyflie", "--out", str(path)]) == 0
    )
    return path


def test_a_horizon_the_test_flights_cannot_judge_is_refused_before_any_fit(imported, tmp_path, capsys):
    from mjlearn.data import Dataset

    test, out = one_flight(tmp_path), tmp_path / "cmp"
    longest = int(Dataset.load(test).lengths.max())
    capsys.readouterr()
    argv = ["compare-models", "--data", str(imported), "--test-data", str(test), "--models", "lstsq"]
    for horizon, code, gist in (
        (
            longest + 1,
            2,
            f"use a horizon of at most {longest - 1}",
        ),  # the table's k would run past the curves
        (longest, 2, f"use a horizon of at most {longest - 1}"),  # one flight: no spread to normalise by
    ):
        assert main([*argv, "--horizon", str(horizon), "--out", str(out)]) == code
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and gist in err, err
        assert not out.exists()
    assert main([*argv, "--horizon", str(longest - 1), "--out", str(out)]) == 0  # the advice works


def test_an_evaluation_folder_never_mixes_two_runs(imported, tmp_path, capsys):
    model, out = tmp_path / "model", tmp_path / "eval"
    assert main(["train", "--data", str(imported), "--model", "lstsq", "--out", str(model)]) == 0
    out.mkdir()
    for name in ("kstep.json", "trajectories.png", "kstep.png"):
        (out / name).write_text("an earlier evaluation's")
    one = one_flight(tmp_path)
    evaluate = ["evaluate", "--model", str(model), "--data", str(one), "--out", str(out)]
    capsys.readouterr()
    for flags, code, gist in (
        (["--horizon", "100000"], 2, "hold 1 start point(s)"),
        (["--starts", "0"], 2, "needs at least 2 start points"),
    ):
        assert main([*evaluate, *flags]) == code
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and gist in err, err
        assert (out / "kstep.png").read_text() == "an earlier evaluation's"  # refused: nothing touched
    assert main([*evaluate, "--horizon", "5"]) == 0
    assert all(
        (out / name).read_bytes()[:4] != b"an e" for name in ("kstep.json", "trajectories.png", "kstep.png")
    )


def test_compare_models_flies_a_twin_robot_file_per_physics_entry(tmp_path, capsys):
    """Flights of a perturbed Crazyflie (thrust, inertia, motor lag, one step of latency), judged by the
    nominal MJCF and by the perturbed MJCF given as `twin:robot=PATH`: the twin, which takes its latency
    and motor lag from its file, predicts the held-out flights far better at every reported k (not
    exactly: each step's motors start at the previous command, the filter's state being unobserved)."""
    robot = load_robot("crazyflie")
    true = Parameters((1.15, 0.85, 1.1, 0.9), 0.0, (1.25, 0.75, 1.2), 0.035, 1, (0.0, 0.0, 0.0))
    twin = write_twin(twin_spec(robot, true), tmp_path / "crazyflie_twin.xml", "perturbed for a test")
    config = CollectConfig(robot=str(twin), controller="pid-noise", episodes=8, steps=100, obs="imu", seed=1)
    data = collect(config)[0]
    data = dataclasses.replace(
        data, meta=data.meta.replace(robot="crazyflie", robot_digest="", robot_file="")
    )
    data.save(tmp_path / "log.npz")  # a log of the real robot: the nominal MJCF's name, its own physics
    argv = ["compare-models", "--data", str(tmp_path / "log.npz"), "--models", "physics,physics@twin"]
    argv += ["--model-option", f"twin:robot={twin}", "--split", "0.5,0.2,0.3", "--out", str(tmp_path / "cmp")]
    assert main(argv) == 0, capsys.readouterr().err
    results = json.loads((tmp_path / "cmp" / "results.json").read_text())
    rows = {r["name"]: r for r in results["rows"]}
    for k in ("1", "3", "10", "25"):
        nominal, calibrated = (rows[name]["kstep"][k]["mean"]["mean"] for name in ("physics", "twin"))
        assert calibrated < 0.5 * nominal, (k, calibrated, nominal)
    assert (rows["twin"]["crosses_1"] or 26) > rows["physics"]["crosses_1"]  # None: not up to k = 25
    assert "| twin | 1/1 | deterministic |" in (tmp_path / "cmp" / "table.md").read_text()
