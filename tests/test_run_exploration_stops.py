"""`mjlearn run` never fits on an exploration cut short: collect returns quietly when Ctrl-C or memory
stopped it, and the run stops there (130, or 4 in one line for memory), the episodes flown kept in
data.npz and marked interrupted."""

from __future__ import annotations

import argparse
import dataclasses

import pytest

from mjlearn.cli import _report
from mjlearn.data import Dataset
from mjlearn.experiments.collect import (
    STOPPED_BY_INTERRUPT,
    STOPPED_BY_MEMORY,
    CollectConfig,
    _recorded,
    collect,
)
from mjlearn.experiments.run import _stop_if_cut_short
from mjlearn.sim.loop import EpisodeRecord
from mjlearn.sim.recorder import Recorder


@pytest.fixture(scope="module")
def flown():
    """Three episodes of a collection asked for five, as collect returns it when cut short."""
    data, summary = collect(CollectConfig(robot="crazyflie", controller="pid-noise", episodes=3, steps=10))
    return data, dataclasses.replace(summary, requested=5)


def _cut_short(flown, stopped_by: str):
    data, summary = flown
    recorder = Recorder(data.meta)
    for i in range(data.n_episodes):
        recorder.add_episode(*data.episode(i), _record(data, i))
    return _recorded(recorder, stopped_by, summary.requested)[0], dataclasses.replace(
        summary, stopped_by=stopped_by
    )


def _record(data: Dataset, i: int) -> EpisodeRecord:
    steps = data.episode(i)[2].shape[0]
    return EpisodeRecord(steps, steps * data.meta.control_dt, "time_limit", 0, 0.0)


def test_out_of_memory_while_exploring_stops_the_run_in_one_line_with_the_data_kept(flown, tmp_path, capsys):
    data, summary = _cut_short(flown, STOPPED_BY_MEMORY)
    path = tmp_path / "data.npz"
    call = argparse.Namespace(command="run", debug=False)
    assert _report(call, lambda: _stop_if_cut_short(summary, data, path)) == 4
    err = capsys.readouterr().err
    assert err == (
        f"mjlearn run: error: out of memory after 3 of 5 exploration episodes, before any fit: {path} "
        "holds the 3 finished (marked interrupted); ask for fewer --explore-episodes or free memory\n"
    )
    kept = Dataset.load(path)
    assert kept.n_episodes == 3 and kept.meta.interrupted
    assert kept.meta.collect_report["stopped_by"] == STOPPED_BY_MEMORY


def test_ctrl_c_while_exploring_stops_the_run_with_the_data_kept(flown, tmp_path):
    data, summary = _cut_short(flown, STOPPED_BY_INTERRUPT)
    with pytest.raises(KeyboardInterrupt):
        _stop_if_cut_short(summary, data, tmp_path / "data.npz")
    assert Dataset.load(tmp_path / "data.npz").meta.collect_report["stopped_by"] == STOPPED_BY_INTERRUPT


def test_a_finished_exploration_goes_on(flown, tmp_path):
    data, summary = flown
    _stop_if_cut_short(summary, data, tmp_path / "data.npz")
    assert not (tmp_path / "data.npz").exists()  # _explore writes it, once
