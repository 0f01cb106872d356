"""`--config FILE.toml` and `--print-config`: the same fields as the flags, flags win, one resolved config."""

from __future__ import annotations

import json

import pytest

from mjlearn.cli import main


def write(path, text: str):
    path.write_text(text)
    return path


def test_run_reads_the_file_flags_override_it_and_config_json_is_what_print_config_prints(tmp_path, capsys):
    config = write(
        tmp_path / "run.toml",
        """
robot = "crazyflie"
model = "oracle"
planner = "random"
seed = 5
seconds = 0.1
no-video = true
sim_threads = 1
planner-option = { samples = 20, horizon = 5 }
""",
    )
    out = tmp_path / "run"
    argv = ["run", "--config", str(config), "--seed", "2", "--out", str(out)]
    assert main([*argv, "--print-config"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert not out.exists()  # --print-config runs nothing
    assert (printed["robot"], printed["model"], printed["seconds"], printed["video"]) == (
        "crazyflie",
        "oracle",
        0.1,
        False,
    )
    assert printed["seed"] == 2  # the flag beats the file's 5
    # the file's planner options over the robot's stack default (its MPC's sigma of 1 mN)
    assert printed["planner_options"] == {"samples": 20, "sigma": 0.001, "horizon": 5}
    assert printed["objective"] == "hover" and printed["explore_episodes"] == 15  # resolved per robot
    assert main(argv) == 0, capsys.readouterr().err
    assert json.loads((out / "config.json").read_text()) == printed


def test_a_flag_given_with_its_default_value_still_beats_the_file(tmp_path, capsys):
    config = write(tmp_path / "run.toml", 'robot = "crazyflie"\ntask = "fly-out"\nseed = 4\n')
    assert main(["run", "--config", str(config), "--task", "hover", "--seed", "0", "--print-config"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert (printed["task"], printed["seed"]) == ("hover", 0)


def test_key_value_options_merge_key_by_key_with_the_command_line_winning(tmp_path, capsys):
    config = write(
        tmp_path / "run.toml",
        'robot = "crazyflie"\nmodel-option = { epochs = 100 }\nplanner-option = { samples = 80, noise_beta = 2.5 }\n',
    )
    argv = ["run", "--config", str(config), "--model-option", "hidden=64", "--planner-option", "samples=40"]
    assert main([*argv, "--print-config"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["model_options"]["epochs"] == 100 and printed["model_options"]["hidden"] == 64
    assert printed["planner_options"]["samples"] == 40 and printed["planner_options"]["noise_beta"] == 2.5


def test_unknown_keys_name_the_valid_keys_and_the_file(tmp_path, capsys):
    config = write(tmp_path / "bad.toml", 'robot = "crazyflie"\nexplore_episode = 3\n')
    assert main(["run", "--config", str(config), "--print-config"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "unknown key 'explore_episode'" in err and "bad.toml" in err
    assert "explore-episodes" in err and "planner-option" in err  # the valid keys


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("seed = 1.5", "seed must be a whole number"),
        ("seconds = 'long'", "seconds must be a number"),
        ("no-video = 1", "no-video must be true or false"),
        ("model-option = 3", "model-option must be a table"),
        ("robot = [", "is not valid TOML"),
    ],
)
def test_values_of_the_wrong_kind_are_refused_naming_the_key(tmp_path, capsys, text, message):
    config = write(tmp_path / "bad.toml", text + "\n")
    assert main(["run", "--config", str(config), "--print-config"]) == 2
    err = capsys.readouterr().err
    assert message in err and "bad.toml" in err


def test_a_missing_config_file_is_one_line(tmp_path, capsys):
    assert main(["run", "--config", str(tmp_path / "nope.toml")]) == 2
    assert "config file" in capsys.readouterr().err


def test_train_takes_its_required_flags_from_the_file(tmp_path, capsys):
    config = write(
        tmp_path / "train.toml", 'data = "d.npz"\nmodel = "mlp"\nout = "m"\nepochs = 7\nhidden = 16\n'
    )
    assert main(["train", "--config", str(config), "--hidden", "32", "--print-config"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert (printed["model"], printed["data"], printed["out"]) == ("mlp", "d.npz", "m")
    assert (printed["config"]["epochs"], printed["config"]["hidden"]) == (7, 32)
    assert main(["train", "--model", "mlp", "--out", "m"]) == 2
    assert "--data is required" in capsys.readouterr().err
    bad = write(tmp_path / "bad.toml", 'data = "d.npz"\nmodel = "nosuch"\nout = "m"\n')
    assert main(["train", "--config", str(bad)]) == 2
    assert "model must be one of" in capsys.readouterr().err


def test_collect_reads_lists_for_comma_separated_flags(tmp_path, capsys):
    config = write(
        tmp_path / "collect.toml",
        'robot = "crazyflie"\nepisodes = 3\nobs = ["z", "vz"]\nnoise = [0.01, 0.02]\nrate = 25\n',
    )
    assert main(["collect", "--config", str(config), "--print-config"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert (printed["robot"], printed["episodes"], printed["obs"]) == ("crazyflie", 3, "z,vz")
    assert printed["noise"] == [0.01, 0.02] and printed["rate_hz"] == 25.0


def test_a_study_reads_its_axes_and_base_from_the_file(tmp_path, capsys):
    config = write(
        tmp_path / "study.toml",
        'robot = "crazyflie"\nvary = ["noise=0,0.01", "model=lstsq,mlp"]\nseeds = 2\nseconds = 0.5\n',
    )
    assert main(["study", "--config", str(config), "--seeds", "4", "--print-config"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["axes"] == [
        {"field": "noise", "values": [0.0, 0.01]},
        {"field": "model", "values": ["lstsq", "mlp"]},
    ]
    assert printed["seeds"] == 4 and printed["base"]["robot"] == "crazyflie"  # the flag beats the file
    assert printed["base"]["seconds"] == 0.5
    both = write(tmp_path / "both.toml", 'vary = ["noise=0,0.01"]\nnoise = 0.01\n')  # an axis and fixed
    assert main(["study", "--config", str(both), "--print-config"]) == 2
    assert "--vary noise and --noise both set noise" in capsys.readouterr().err


def test_trains_shortcuts_from_the_file_yield_to_the_command_lines_model_option(tmp_path, capsys):
    config = write(tmp_path / "train.toml", 'model = "mlp"\nepochs = 100\n')
    base = ["train", "--data", "x.npz", "--out", str(tmp_path / "m"), "--print-config"]
    assert main([*base, "--config", str(config), "--model-option", "epochs=5"]) == 0
    assert json.loads(capsys.readouterr().out)["config"]["epochs"] == 5  # the command line wins
    assert main([*base, "--model", "mlp", "--model-option", "epochs=5", "--epochs", "7"]) == 0
    assert json.loads(capsys.readouterr().out)["config"]["epochs"] == 7  # a shortcut beats its option
