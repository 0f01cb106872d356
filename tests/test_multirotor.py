"""Any multirotor flies: airframes generated from a few numbers (mjlearn.robots.family, the engine of
scripts/make_multirotor.py), quadrotors at 25 g, 300 g and 2 kg and a hexarotor, load as robots and fly
the PID of eqs. 7-9 and the LQR; the allocation keeps the actuator limits and makes a feasible wrench
exactly (to the rounding of the products involved)."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from rounding import EPS

from mjlearn import suite
from mjlearn.cli import main
from mjlearn.controllers.pid import motor_retention
from mjlearn.controllers.registry import make_controller
from mjlearn.errors import ActionError, ConfigError
from mjlearn.evaluation import flight_metrics
from mjlearn.models import load_model, make_model
from mjlearn.robots import load_robot
from mjlearn.robots.allocation import Allocation
from mjlearn.robots.family import Airframe, mjcf
from mjlearn.sim.loop import run_episode
from mjlearn.sim.recorder import Recorder

FRAMES = {
    "quad_25g": Airframe(name="quad_25g", mass=0.025, arm=0.04, thrust_to_weight=2.2),
    "quad_300g": Airframe(name="quad_300g", mass=0.3, arm=0.1),
    "quad_2kg": Airframe(name="quad_2kg", mass=2.0, arm=0.25, thrust_to_weight=1.8),
    "hexa_300g": Airframe(name="hexa_300g", rotors=6, mass=0.3, arm=0.1),
}
ALL = {
    **FRAMES,
    "plus_500g": Airframe(name="plus_500g", layout="plus", mass=0.5, arm=0.12, motor_tau=0.03),
    "octo_1kg": Airframe(name="octo_1kg", rotors=8, mass=1.0, arm=0.2),
}


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("family")
    paths = {}
    for name, frame in ALL.items():
        paths[name] = folder / f"{name}.xml"
        paths[name].write_text(mjcf(frame))
    return paths


def test_a_generated_airframe_is_the_robot_its_numbers_describe(files) -> None:
    for name in ("quad_300g", "hexa_300g", "octo_1kg", "plus_500g"):
        robot, frame = load_robot(files[name]), ALL[name]
        weight = robot.mass * robot.gravity
        assert robot.nu == frame.rotors == robot.mixer.shape[1]
        assert robot.has_yaw_authority and np.linalg.matrix_rank(robot.mixer) == 4
        np.testing.assert_allclose(robot.hover_thrust, weight / robot.nu, rtol=64 * robot.nu * EPS)
        np.testing.assert_allclose(
            robot.mixer[0] @ robot.ctrl_high, frame.thrust_to_weight * weight, rtol=1e-8
        )
        np.testing.assert_allclose(robot.size, frame.arm, rtol=1e-6)
        assert robot.n_substeps >= 10
    lagged = load_robot(files["plus_500g"])
    np.testing.assert_array_equal(lagged.motor_tau, 0.03)
    assert lagged.physics_dt <= 0.03 / 2
    # plus layout: a rotor on the nose, so pitching from it is one rotor's arm; X: none on an axis
    plus = load_robot(files["plus_500g"]).mixer
    x = load_robot(files["quad_300g"]).mixer
    assert np.isclose(np.abs(plus[2]).max(), 0.12, rtol=1e-6) and np.isclose(np.abs(x[2]).max(), 0.1 / 2**0.5)


def test_the_generator_refuses_airframes_it_cannot_build() -> None:
    for bad in ({"rotors": 5}, {"rotors": 2}, {"layout": "h"}, {"mass": 0.0}, {"thrust_to_weight": 1.0}):
        with pytest.raises(ConfigError):
            Airframe(**bad)


def test_the_script_writes_a_file_every_verb_loads(tmp_path, capsys, monkeypatch) -> None:
    path = tmp_path / "hexa.xml"
    script = Path(__file__).resolve().parents[1] / "scripts" / "make_multirotor.py"
    monkeypatch.setattr(sys, "argv", [str(script), str(path), "--rotors", "6", "--mass", "0.8"])
    with pytest.raises(SystemExit) as done:
        runpy.run_path(str(script), run_name="__main__")
    assert done.value.code == 0 and "6 rotors" in capsys.readouterr().out
    assert main(["robots", str(path)]) == 0
    assert main(["rollout", "--robot", str(path), "--controller", "pid", "--seconds", "1"]) == 0
    monkeypatch.setattr(sys, "argv", [str(script), str(tmp_path / "bad.xml"), "--rotors", "5"])
    with pytest.raises(SystemExit) as refused:
        runpy.run_path(str(script), run_name="__main__")
    assert refused.value.code == 2 and "even number" in capsys.readouterr().err


def _wrench_tolerance(allocation: Allocation, commands: np.ndarray) -> np.ndarray:
    """Rounding of M u (n terms) and of the pseudo-inverse's solve (its condition number)."""
    cond = np.linalg.cond(allocation.mixer)
    return 64 * cond * allocation.mixer.shape[1] * EPS * (np.abs(allocation.mixer) @ np.abs(commands))


@pytest.mark.parametrize("name", ["quad_300g", "hexa_300g", "octo_1kg"])
def test_allocation_makes_every_feasible_wrench_exactly_inside_the_limits(files, name) -> None:
    robot = load_robot(files[name])
    allocation = robot.allocation
    rng = np.random.default_rng(0)
    bounded = 0
    for _ in range(200):
        wanted = rng.uniform(robot.ctrl_low, robot.ctrl_high)
        at_limits = rng.random(robot.nu) < 0.3  # some commands at a limit: the edges of the feasible set
        edge = np.where(rng.random(robot.nu) < 0.5, robot.ctrl_low, robot.ctrl_high)
        wanted = np.where(at_limits, edge, wanted)
        wrench = robot.mixer @ wanted
        commands, exact = allocation.solve(wrench)
        bounded += not exact
        assert np.all(commands >= robot.ctrl_low) and np.all(commands <= robot.ctrl_high)
        assert np.all(np.abs(robot.mixer @ commands - wrench) <= _wrench_tolerance(allocation, wanted))
    # the bounded solve made some of them: with spare rotors, the pseudo-inverse's least-norm commands
    # leave the range for wrenches others make; with four, commands at a limit round just outside it
    assert bounded > 0


@pytest.mark.parametrize("name", ["quad_300g", "hexa_300g"])
def test_allocation_of_an_unreachable_wrench_stays_in_range_and_beats_clipping(files, name) -> None:
    robot = load_robot(files[name])
    allocation = robot.allocation
    weights = allocation.row_weights
    rng = np.random.default_rng(1)
    for _ in range(50):
        wrench = robot.mixer @ rng.uniform(robot.ctrl_low - robot.ctrl_high, 2 * robot.ctrl_high)
        commands, exact = allocation.solve(wrench)
        assert np.all(commands >= robot.ctrl_low) and np.all(commands <= robot.ctrl_high)
        clipped = robot.clip(allocation.pseudo_inverse @ wrench)
        if not exact:
            error = np.linalg.norm(weights * (robot.mixer @ commands - wrench))
            assert error <= np.linalg.norm(weights * (robot.mixer @ clipped - wrench)) * (1 + 1e-9)


def _fly(path: Path, controller: str, seed: int = 0) -> tuple[dict, np.ndarray]:
    """The flight's metrics and its (T + 1, 3) position offsets from the target."""
    robot = load_robot(path)
    env = suite.load(str(path), "hover", task_kwargs={"random": seed})
    recorder = Recorder()
    seconds = robot.param("episode_seconds")
    pilot = make_controller(controller, robot, target=env.task.target, seed=seed)
    record = run_episode(env, pilot, [recorder], seconds=seconds, observer_seed=seed)
    flown = recorder.dataset()
    metrics = flight_metrics(robot, "hover", flown.states, record, env.task.target, seconds, flown.actions)
    return metrics, flown.states[:, :3] - env.task.target


@pytest.mark.parametrize("name", [*FRAMES, "plus_500g"])
def test_the_pid_holds_altitude_and_tilt_on_every_airframe(files, name) -> None:
    robot = load_robot(files[name])
    metrics, _ = _fly(files[name], "pid")
    assert metrics["end_reason"] == "time_limit"
    # eqs. 7-9 hold altitude and attitude only (x-y drifts by design): within half the robot's size
    # of the hover height in RMS, and never tilted past half the tilt limit
    assert metrics["alt_rms_m"] <= 0.5 * robot.size
    assert metrics["tilt_max_rad"] <= 0.5 * robot.param("tilt_limit")


# with motor lag: the generated plus quad (30 ms, no latency) and the shipped realistic Crazyflie (69 ms
# motors drawn +-10 %, 20 ms latency, noisy sensors, an attitude filter)
LAGGED = ("plus_500g", "crazyflie_real")


@pytest.mark.parametrize("name", [*FRAMES, *LAGGED])
def test_the_lqr_holds_position_within_half_the_robot_size_once_settled(files, name) -> None:
    path = files.get(name, name)
    robot = load_robot(path)
    metrics, offsets = _fly(path, "lqr")
    assert metrics["end_reason"] == "time_limit"
    # from a start ~1.5 sizes off (the start noise scales with the size), settled in the first half of
    # the 10 s: the second half holds within half the size (RMS); the whole flight within the size
    held = offsets[len(offsets) // 2 :]
    assert np.sqrt(np.mean(np.sum(held**2, axis=1))) <= 0.5 * robot.size
    assert metrics["pos_rms_m"] <= robot.size


def test_the_lqr_knows_its_motors_thrust_from_the_commands_it_sent(files) -> None:
    """The lagged quad's LQR is designed on MuJoCo's activations too; the controller propagates them
    from its own commands through the linearisation, which for MuJoCo's linear filter is exact."""
    path = files["plus_500g"]
    robot = load_robot(path)
    env = suite.load(str(path), "hover", task_kwargs={"random": 0})
    pilot = make_controller("lqr", robot, target=env.task.target, seed=0)
    assert pilot.model.internal == robot.nu and pilot.gain.K.shape == (robot.nu, 12 + robot.nu)
    run_episode(env, pilot, [], seconds=2.0, observer_seed=0)
    act = env.physics.data.act
    assert np.abs(act - robot.hover_thrust).max() > 1e-3 * robot.hover_thrust.max()  # the motors moved
    # the filter's centred differences are exact but for rounding, ~EPS / 1e-6 per step (the
    # linearisation's step), over the 100 control steps flown: within sqrt(EPS) of the thrust
    np.testing.assert_allclose(
        robot.hover_thrust + pilot.internal, act, rtol=0, atol=EPS**0.5 * robot.ctrl_high.max()
    )


def test_the_pids_motor_retention_is_mujocos_filter_over_a_control_step(files) -> None:
    """The lag compensation's r: MuJoCo's Euler step of act' = (c - act) / tau, n_substeps of them."""
    robot = load_robot(files["plus_500g"])
    expected = (1.0 - robot.physics_dt / 0.03) ** robot.n_substeps
    # centred differences of a linear map: exact but for rounding, ~EPS / 1e-6 (the step) per entry
    np.testing.assert_allclose(motor_retention(robot), expected, rtol=0, atol=1e-8)
    assert np.all(motor_retention(load_robot(files["quad_300g"])) == 0.0)


def test_the_hover_feasibility_bound_follows_the_physics_and_holds_the_task_starts() -> None:
    """scripts/hover_feasibility.py: the least peak excursion from a tilted start grows as g theta^2 /
    alpha (the small-angle chain's one length), from a pure offset it is that offset (staying put is
    feasible, nothing is less), and the task's starts (narrowed by robots.start_spread where the
    authority is weak) are all holdable on Menagerie cf2 (0.42 rad/s^2) as on the Crazyflie."""
    tests = Path(__file__).resolve().parent
    script = runpy.run_path(str(tests.parent / "scripts" / "hover_feasibility.py"))
    least_peaks, shares = script["least_peaks"], script["infeasible_shares"]
    tilted = np.array([[0.0, 0.0, 0.05, 0.0], [0.0, 0.0, 0.1, 0.0]])
    weak, strong = (least_peaks(alpha, 9.81, 0.02, 200, tilted) for alpha in (0.4175, 0.835))
    # the 20 ms hold against time scales sqrt(theta / alpha) of 0.25-0.5 s: within a few per cent
    np.testing.assert_allclose(weak[1] / weak[0], 4.0, rtol=0.05)
    np.testing.assert_allclose(weak / strong, 2.0, rtol=0.05)
    offsets = np.array([[0.1, 0.0, 0.0, 0.0], [-0.03, 0.0, 0.0, 0.0]])
    np.testing.assert_allclose(least_peaks(0.4, 9.81, 0.02, 100, offsets), np.abs(offsets[:, 0]), rtol=1e-6)
    for robot in (load_robot("crazyflie"), load_robot(tests / "menagerie" / "cf2.xml")):
        assert all(q == 0.0 for q in shares(robot, 20, 4.0, 0).values())


def test_the_gym_interfaces_act_with_one_number_per_rotor(files) -> None:
    gymnasium = pytest.importorskip("gymnasium")
    import mjlearn.gym  # noqa: F401  (registers the ids)

    for normalised in ("", "Norm"):
        env = gymnasium.make(f"mjlearn/CrazyflieHover{normalised}-v0", robot=str(files["hexa_300g"]))
        env.reset(seed=0)
        assert env.action_space.shape == (6,)
        _, reward, *_ = env.step(env.action_space.sample())
        assert np.isfinite(reward)
        with pytest.raises(ActionError, match=r"shape \(6,\)"):
            env.step(np.zeros(4))


def test_a_model_fitted_on_a_hexarotor_takes_its_six_actions_and_keeps_them_when_saved(
    files, tmp_path
) -> None:
    robot = load_robot(files["hexa_300g"])
    recorder = Recorder()
    for seed in range(3):
        env = suite.load(str(files["hexa_300g"]), "hover", task_kwargs={"random": seed})
        noisy = make_controller("pid-noise", robot, target=env.task.target, seed=seed)
        run_episode(env, noisy, [recorder], seconds=1.0, observer_seed=seed)
    data = recorder.dataset()
    assert data.actions.shape[1] == 6 and data.meta.action_names == tuple(f"thrust_{i}" for i in range(1, 7))
    model = make_model("lstsq", robot.name, data.variables)
    model.fit(data)
    x, u = data.states[:5], data.actions[:5]
    predicted = model.predict(torch.as_tensor(x), torch.as_tensor(u))
    model.save(tmp_path / "model.pt")
    loaded = load_model(tmp_path / "model.pt")
    assert loaded.n_actions == 6
    torch.testing.assert_close(
        loaded.predict(torch.as_tensor(x), torch.as_tensor(u)), predicted, rtol=0, atol=0
    )
    with pytest.raises(ConfigError, match=r"u of shape \(N, 6\)"):
        model.predict(torch.as_tensor(x), torch.as_tensor(u[:, :4]))
