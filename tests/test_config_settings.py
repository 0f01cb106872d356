"""The run config declared once: every RunConfig field is a setting whose flag, TOML key and bounds are
generated from it, and a flag that means the same is spelled the same in run, study and compare."""

from __future__ import annotations

import argparse
import dataclasses
import json

import pytest

from mjlearn.cli import build_parser, main
from mjlearn.cli import compare as compare_cli
from mjlearn.cli import run as run_cli
from mjlearn.core.settings import Setting, declared, setting
from mjlearn.errors import ConfigError
from mjlearn.experiments.config import RunConfig


def parse(*argv: str) -> argparse.Namespace:
    return build_parser().parse_args(list(argv))


def flags_of(verb: str) -> set[str]:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return {s for action in sub.choices[verb]._actions for s in action.option_strings}


def test_every_run_config_field_is_a_setting_with_a_run_flag_and_a_study_flag():
    settings = declared(RunConfig)
    assert list(settings) == [f.name for f in dataclasses.fields(RunConfig)]
    for verb in ("run", "study"):
        missing = {f"--{s.flag}" for s in settings.values()} - flags_of(verb)
        assert not missing, f"{verb} lacks {missing}"


def test_the_default_flags_give_the_default_config():
    args = parse("run")
    run_cli.resolve_threads(args, "run")
    assert run_cli.config_from_args(args) == RunConfig()


def test_flags_parse_in_the_fields_types():
    argv = ["run", "--seed", "4", "--seconds", "0.5", "--no-offset-free", "--planner-option", "samples=20"]
    config = run_cli.config_from_args(parse(*argv, "--compute-delay", "--controller", "bptt"))
    assert (config.seed, config.seconds, config.offset_free, config.compute_delay) == (4, 0.5, False, True)
    assert config.planner_options == (("samples", 20),) and config.controller == "bptt"
    with pytest.raises(SystemExit):  # a Literal's values are the flag's choices
        parse("run", "--controller", "nosuch")


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("fps", 0, "fps must be a whole number >= 1, got 0"),
        ("iterations", -1, "iterations must be a whole number >= 0, got -1"),
        ("offset_window", 1.5, "offset_window must be a whole number >= 1, got 1.5"),
        ("eval_episodes", True, "eval_episodes must be a whole number >= 1, got True"),
        ("seconds", 0.0, "seconds must be a finite number > 0, got 0.0"),
        ("seconds", float("inf"), "seconds must be a finite number > 0, got inf"),
        ("noise", -0.1, "noise must be a finite number >= 0, got -0.1"),
        ("sigma", float("nan"), "sigma must be a finite number >= 0, got nan"),
        ("robot_seed", -1, "robot_seed must be a whole number in [0, 2147483647], got -1"),
    ],
)
def test_each_setting_is_checked_against_its_declared_bounds(field, value, message):
    with pytest.raises(ConfigError) as error:
        RunConfig(**{field: value})
    assert str(error.value) == message


def test_a_declared_bound_is_one_bound_and_a_setting_is_one_type():
    with pytest.raises(ValueError, match="one lower bound"):
        Setting(low=0, above=0)

    @dataclasses.dataclass(frozen=True)
    class Two:
        value: int | str = setting(1)

    with pytest.raises(TypeError, match="one type"):
        declared(Two)


@pytest.mark.parametrize(
    ("argv", "video"),
    [
        (["run"], True),
        (["run", "--no-video"], False),
        (["run", "--video"], True),
        (["study"], False),
        (["study", "--video"], True),
        (["study", "--no-video"], False),
        (["compare"], False),
        (["compare", "--video"], True),
        (["compare", "--no-video"], False),
    ],
)
def test_video_is_one_pair_of_flags_in_every_verb_with_each_verbs_default(argv, video):
    assert parse(*argv).video is video


def test_compare_builds_its_base_run_from_the_shared_flags():
    args = parse("compare", "--video", "--seconds", "0.2", "--no-lqr-guide", "--planner-option", "samples=9")
    settings = compare_cli.settings_from_args(RunConfig, args)
    assert (settings["video"], settings["seconds"], settings["lqr_guide"]) == (True, 0.2, False)
    assert settings["planner_options"] == (("samples", 9),)
    assert "robot" not in settings  # compare's robots are its own flag (--robots)


def test_study_video_in_a_config_file_and_its_cells(tmp_path, capsys):
    config = tmp_path / "study.toml"
    config.write_text('video = true\nseeds = 1\nseconds = 0.1\nmodel = "oracle"\n')
    assert main(["study", "--config", str(config), "--print-config"]) == 0
    assert json.loads(capsys.readouterr().out)["base"]["video"] is True
