"""Datasets: exact file round trips, episode-respecting splits and transitions, refusal of bad files."""

import numpy as np
import pytest

import mjlearn  # noqa: F401  (sets MUJOCO_GL first)
from mjlearn.collect import CollectConfig, collect
from mjlearn.data import Dataset, DatasetMeta
from mjlearn.errors import ConfigError, DatasetError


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
