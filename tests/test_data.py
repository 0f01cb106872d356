"""Datasets: exact file round trips, episode-respecting splits and transitions, refusal of bad files."""

import json

import numpy as np
import pytest
from model_data import flight

import mjlearn  # noqa: F401  (sets MUJOCO_GL first)
from mjlearn.cli import main
from mjlearn.data import Dataset, DatasetMeta
from mjlearn.errors import ConfigError, DatasetError
from mjlearn.experiments.collect import CollectConfig, collect


def labelled(lengths, robot="crazyflie") -> Dataset:
    """Episode e's states are all e, its actions all 100 + e: any mixing of episodes shows."""
    lengths = np.asarray(lengths, dtype=np.int64)
    states = np.concatenate([np.full((t + 1, 12), float(e)) for e, t in enumerate(lengths)])
    states[:, 0] = np.concatenate([np.arange(t + 1) for t in lengths])  # time index within the episode
    actions = np.concatenate([np.full((t, 4), 100.0 + e) for e, t in enumerate(lengths)])
    meta = DatasetMeta(robot=robot, control_dt=0.02, end_reasons=("time_limit",) * len(lengths))
    return Dataset(states=states, observations=states.copy(), actions=actions, lengths=lengths, meta=meta)


@pytest.fixture(scope="module")
def collected():
    config = CollectConfig(
        robot="crazyflie", controller="pid-noise", episodes=4, steps=8, obs="imu", noise=0.01
    )
    return collect(config)[0]


def test_round_trip_is_exact(tmp_path, collected):
    path = collected.save(tmp_path / "d.npz")
    loaded = Dataset.load(path, robot="crazyflie")
    for name in ("states", "observations", "actions", "lengths"):
        original, back = getattr(collected, name), getattr(loaded, name)
        assert back.dtype == original.dtype and np.array_equal(back, original)
    assert loaded.meta == collected.meta
    assert loaded.seconds == pytest.approx(collected.n_transitions * 0.02)


def test_transitions_never_cross_an_episode_boundary():
    data = labelled([3, 1, 4, 0, 2])
    x, u, x_next = data.transitions("states")
    assert len(x) == len(u) == len(x_next) == data.n_transitions == 10
    assert np.array_equal(x[:, 1], x_next[:, 1]) and np.array_equal(u[:, 0] - 100.0, x[:, 1])
    assert np.array_equal(x_next[:, 0], x[:, 0] + 1)  # consecutive steps of one episode
    with pytest.raises(ConfigError):
        data.transitions("actions")


def test_split_keeps_whole_episodes_in_one_part():
    data = labelled(np.arange(1, 21))
    parts = data.split((0.8, 0.1, 0.1), seed=3)
    assert [p.n_episodes for p in parts] == [16, 2, 2]
    seen = [sorted({int(s) for s in p.states[:, 1]}) for p in parts]
    assert sorted(sum(seen, [])) == list(range(20))  # every episode once, in exactly one part
    for part in parts:
        for e in range(part.n_episodes):
            states, _, actions = part.episode(e)
            label = states[0, 1]
            assert np.all(states[:, 1] == label) and np.all(actions == 100.0 + label)
            assert len(states) == label + 2  # episode `label` has label + 1 steps, all of them
    assert [p.n_episodes for p in data.split((0.8, 0.1, 0.1), seed=3)] == [16, 2, 2]
    with pytest.raises(ConfigError):
        data.split((0.5, 0.6))


def one_flight(lengths) -> Dataset:
    """`labelled` episodes recorded as continuous runs of one flight (a log of one long flight)."""
    data = labelled(lengths)
    return Dataset(
        data.states,
        data.observations,
        data.actions,
        data.lengths,
        data.meta.replace(flights=(0,) * len(lengths)),
    )


def recorded_steps(part: Dataset, data: Dataset) -> list[int]:
    """Each transition of `part` as its index in `data`'s recorded order (checking it is that step)."""
    starts = np.concatenate([[0], np.cumsum(data.lengths)[:-1]])
    steps = []
    for e in range(part.n_episodes):
        states, _, actions = part.episode(e)
        episode, first = int(states[0, 1]), int(states[0, 0])
        assert np.array_equal(states[:, 0], first + np.arange(len(states)))  # consecutive steps
        assert np.all(states[:, 1] == episode) and np.all(actions == 100.0 + episode)
        steps.extend(int(starts[episode]) + first + np.arange(len(actions)))
    return steps


def test_one_flight_splits_into_contiguous_time_blocks_with_a_gap():
    data = one_flight([30, 130, 40])  # 200 steps, cut inside the second and third episodes
    parts = data.split((0.8, 0.1, 0.1), seed=5, gap=5)
    steps = [recorded_steps(p, data) for p in parts]
    assert [len(s) for s in steps] == [152, 19, 19]  # the fractions of 200 - 2 gaps of 5
    for block in steps:
        assert block == list(range(block[0], block[0] + len(block)))  # contiguous in time
    assert steps[1][0] - steps[0][-1] == steps[2][0] - steps[1][-1] == 6  # 5 steps between blocks
    assert steps[0][0] == 0 and steps[2][-1] == 199  # in recorded order: the test block is the last
    assert [p.meta.flights for p in parts] == [(0, 0), (0, 0), (0,)]
    assert [len(p.meta.end_reasons) for p in parts] == [p.n_episodes for p in parts]
    assert [p.n_transitions for p in data.split((0.8, 0.1, 0.1), seed=6, gap=5)] == [152, 19, 19]


def test_a_single_simulated_episode_splits_in_time_and_a_short_one_is_refused():
    data = labelled([200])
    assert data.splits_in_time(3) and not labelled([5, 5, 5]).splits_in_time(3)
    parts = data.split((0.8, 0.1, 0.1))  # the default gap: 25 steps
    assert [p.n_transitions for p in parts] == [120, 15, 15]
    assert all(p.meta.flights == (0,) for p in parts)
    with pytest.raises(ConfigError, match="too short to split in time into 3 blocks 25 steps apart"):
        labelled([52]).split((0.8, 0.1, 0.1))
    with pytest.raises(ConfigError, match="too short"):
        Dataset.from_episodes([], DatasetMeta(robot="crazyflie"), width=12).split((0.8, 0.1, 0.1))


def test_concatenate_appends_episodes_and_refuses_other_robots():
    a, b = labelled([2, 3]), labelled([4])
    both = a.concatenate(b)
    assert both.lengths.tolist() == [2, 3, 4] and both.n_transitions == 9
    assert np.array_equal(both.episode(2)[2], b.episode(0)[2])
    assert len(both.meta.end_reasons) == 3
    with pytest.raises(DatasetError, match="robot"):
        a.concatenate(labelled([1], robot="ionocraft"))


def test_inconsistent_arrays_are_refused():
    data = labelled([2, 2])
    with pytest.raises(DatasetError, match="need"):
        Dataset(data.states[:-1], data.observations[:-1], data.actions, data.lengths)


def test_bad_files_are_refused(tmp_path, collected):
    path = collected.save(tmp_path / "d.npz")
    with pytest.raises(DatasetError, match="does not exist"):
        Dataset.load(tmp_path / "missing.npz")
    with pytest.raises(DatasetError, match="robot"):
        Dataset.load(path, robot="ionocraft")
    truncated = tmp_path / "t.npz"
    truncated.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])
    with pytest.raises(DatasetError, match="truncated or corrupt"):
        Dataset.load(truncated)
    foreign = tmp_path / "f.npz"
    np.savez(foreign, states=np.zeros(3))
    with pytest.raises(DatasetError, match="not an mjlearn dataset"):
        Dataset.load(foreign)


def test_same_seed_gives_the_same_file_bytes(tmp_path):
    config = CollectConfig(robot="ionocraft", episodes=3, steps=10, obs="imu", noise=0.05, seed=11)
    first = collect(config)[0].save(tmp_path / "a.npz").read_bytes()
    second = collect(config)[0].save(tmp_path / "b.npz").read_bytes()
    third = collect(CollectConfig(robot="ionocraft", episodes=3, steps=10, obs="imu", noise=0.05, seed=12))[0]
    assert first == second
    assert not np.array_equal(Dataset.load(tmp_path / "a.npz").states, third.states)


def test_save_is_atomic_and_leaves_no_partial_file(tmp_path, collected):
    path = tmp_path / "d.npz"
    collected.save(path)
    before = path.read_bytes()

    bad = labelled([1])
    bad.meta.extra[("not", "a", "json", "key")] = 1
    with pytest.raises(TypeError):
        bad.save(path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["d.npz"]


def test_metadata_is_typed_and_keeps_what_it_does_not_know(tmp_path):
    data = labelled([2, 3])
    path = data.save(tmp_path / "d.npz")
    assert Dataset.load(path).meta == data.meta
    meta = DatasetMeta.from_json({"robot": "crazyflie", "variables": ["x"], "units": ["m"], "pilot": "ab"})
    assert meta.variables == ("x",) and meta.extra == {"pilot": "ab"}
    assert DatasetMeta.from_json(meta.to_json()) == meta
    with pytest.raises(DatasetError, match="must be a list"):
        DatasetMeta.from_json({"variables": "x"})


def test_from_episodes_stores_episodes_back_to_back():
    episodes = [(np.zeros((t + 1, 12)), np.ones((t + 1, 12)), np.full((t, 4), t)) for t in (2, 5)]
    data = Dataset.from_episodes(episodes, DatasetMeta(robot="crazyflie"))
    assert data.lengths.tolist() == [2, 5] and data.states.shape == (9, 12)
    np.testing.assert_array_equal(data.episode(1)[2], np.full((5, 4), 5))
    empty = Dataset.from_episodes([], DatasetMeta(robot="crazyflie"))
    assert empty.n_episodes == 0 and empty.observations.shape == (0, 12)


def test_train_splits_one_flight_in_time_and_evaluate_fits_its_horizon_to_short_episodes(tmp_path, capsys):
    flight(episodes=1, steps=300).save(tmp_path / "one.npz")
    flight(episodes=3, steps=12, seed=1).save(tmp_path / "short.npz")
    args = ["train", "--data", str(tmp_path / "one.npz"), "--model", "lstsq", "--out", str(tmp_path / "m")]
    assert main(args) == 0
    assert "1 flight(s) for 3 parts: split into contiguous time blocks" in capsys.readouterr().out
    episodes = json.loads((tmp_path / "m" / "metrics.json").read_text())["episodes"]
    assert episodes == {"train": 1, "validation": 1, "test": 1}
    args = ["evaluate", "--model", str(tmp_path / "m"), "--data", str(tmp_path / "short.npz")]
    assert main([*args, "--out", str(tmp_path / "e"), "--starts", "30"]) == 0
    printed = capsys.readouterr().out
    assert "note: horizon 6 (default: at most 50, the longest with 20 start points in the data" in printed
    assert json.loads((tmp_path / "e" / "kstep.json").read_text())["kstep"]["horizon"] == 6  # 3 x 7 starts
