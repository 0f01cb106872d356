"""Every per-robot setting of the full stack: derived from the compiled model, or read from its MJCF.

One rule per setting (`RULES`), from what the compiled model says: mass and inertia (through the
robot's size and weight), the thrust range and hover thrust, the mixer, the actuators' dynamics (motor
time constant, control latency) and the control period. A robot whose best setting differs from its
rule keeps the value in its MJCF's `<custom>` section under the setting's name (`<numeric
name="mpc_horizon" data="10"/>`, `<text name="mpc_planner" data="random"/>` for a name), never in
Python: `robot_settings(robot)` gives each value with its source, "derived (<rule>)" or "read from
<custom>". Nothing here is keyed by a robot's name. The rules, one paragraph each, are in
docs/robots-and-tasks.md ("Derived settings").

The time scales the rules share: the actuator lag (slowest motor time constant plus the latency's
control steps), the PID attitude loop's natural frequency (`attitude_bandwidth`) and the closed-loop
time constant 1 / (zeta omega) it gives.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import mujoco
import numpy as np

from mjlearn.errors import RobotSpecError
from mjlearn.robots.robot import Robot

ATTITUDE_PER_STEP = 0.15  # rad per control step: the attitude loop's natural frequency times the period
ALTITUDE_PER_STEP = 0.04  # rad per control step: the altitude loop's natural frequency times the period
ALTITUDE_RATIO = ALTITUDE_PER_STEP / ATTITUDE_PER_STEP  # at most this share of the attitude loop's
PHASE_MARGIN = math.radians(35.0)  # the attitude loop's least phase margin (an ideal robot's: 37.8 deg)
DAMPING = 0.9  # damping ratio of every PID loop
INTEGRAL_RATIO = 0.1  # a PID's k_i / k_p, in multiples of its loop's natural frequency
FILTER_PER_STEP = 0.5  # N T_s of a PID's derivative filter
EXPLORE_STEPS = 100  # control steps per exploration episode (Table I)
PER_COEFFICIENT = 90  # exploration transitions per coefficient of each output's linear fit
PLANNER_SAMPLES = 100  # N of a planner outside the MPC flight (a policy's labelling MPC, a grid's planners)
SAMPLE_STEPS_PER_SECOND = 3.5e5  # the MPC's compute budget: sampled model steps per second of flight
MPC_SAMPLES = (50, 1000)  # the MPC flight's N, at least and at most
PLANNER_SIGMA = 0.2  # planner noise as a fraction of the exploration sigma
MPC_SIGMA = 0.1  # the MPC flight's planner noise as a fraction of the exploration sigma
CORRELATION = 0.8  # step-to-step correlation of the planners' sampled noise
HISTORY = 3  # past states and actions a model sees on a robot with lag (Lambert et al. 2019)
DEFAULT_PLANNER = "random"  # the planner outside the MPC flight
MPC_PLANNER = "mppi"  # the MPC flight's planner
DERIVED, READ = "derived", "read from <custom>"


@dataclass(frozen=True)
class Setting:
    """One setting's value, its unit and where it came from."""

    name: str
    value: float | int | bool | str
    unit: str
    source: str  # "derived (<rule>)" or "read from <custom>"

    @property
    def derived(self) -> bool:
        return self.source.startswith(DERIVED)


@dataclass(frozen=True)
class Rule:
    """How one setting is derived, and what an MJCF override of it must be."""

    name: str
    # "count" (whole number >= minimum), "number" (> 0), "fraction" (in [0, 1)), "switch" (0 or 1),
    # "name" (text), "param" (a robot parameter of params.DEFAULT_PARAMS, checked there)
    kind: str
    unit: str
    text: str  # the rule, as `mjlearn robots` prints it
    derive: Callable[[Robot, Mapping[str, object]], object]  # (robot, settings so far) -> value
    minimum: int = 1  # counts only

    def __post_init__(self) -> None:
        if self.kind not in ("count", "number", "fraction", "switch", "name", "param"):
            raise ValueError(f"unknown setting kind {self.kind!r}")


@dataclass(frozen=True)
class RobotSettings:
    """A robot's settings, in `RULES` order, then per-model iteration overrides (`iterations_<model>`)."""

    robot: str
    entries: tuple[Setting, ...]

    def __post_init__(self) -> None:
        names = [s.name for s in self.entries]
        if len(set(names)) != len(names):
            raise ValueError(f"settings named twice: {names}")

    def __getitem__(self, name: str) -> float | int | bool | str:
        return self.setting(name).value

    def setting(self, name: str) -> Setting:
        """The entry `name` (KeyError if there is none)."""
        for entry in self.entries:
            if entry.name == name:
                return entry
        raise KeyError(name)

    def iterations(self, model: str) -> int:
        """Model-based RL rounds for `model`'s MPC: its own override, else the robot's `iterations`."""
        name = f"iterations_{model}"
        return int(self[name] if any(s.name == name for s in self.entries) else self["iterations"])


def actuator_lag(robot: Robot) -> float:
    """Seconds between a decision and its thrust: the slowest motor's time constant plus the latency."""
    return float(np.max(robot.motor_tau, initial=0.0)) + robot.control_latency * robot.control_dt


def attitude_bandwidth(robot: Robot, compensated: bool = False) -> float:
    """rad/s: ATTITUDE_PER_STEP per control period, lowered until the loop keeps PHASE_MARGIN (an
    ideal robot's loop has 37.8 degrees, so only an actuator lag lowers it; `phase_margin`)."""
    omega = ATTITUDE_PER_STEP / robot.control_dt
    if phase_margin(robot, omega, compensated) >= PHASE_MARGIN:
        return omega
    low, high = 0.0, omega
    for _ in range(40):  # the margin falls as omega rises: bisect to 1e-12 of omega
        middle = 0.5 * (low + high)
        kept = phase_margin(robot, middle, compensated) >= PHASE_MARGIN
        low, high = (middle, high) if kept else (low, middle)
    return low


def phase_margin(robot: Robot, omega: float, compensated: bool = False) -> float:
    """rad: the phase margin of the PID attitude loop placed at natural frequency `omega`, continuous
    approximation: k_p + k_i / s + k_d s / (1 + s / N) on the inertia's 1 / (I s^2), behind the slowest
    motor's first-order lag 1 / (1 + tau s) (none where the PID `compensated` it) and a delay of the
    latency plus half a control period (the zero-order hold). Raises RobotSpecError if the loop never
    crosses over."""
    dt = robot.control_dt
    tau = 0.0 if compensated else float(np.max(robot.motor_tau, initial=0.0))
    delay = (robot.control_latency + 0.5) * dt
    w = omega * np.logspace(-1, 2, 3001)  # the crossover lies near 2 zeta omega
    s = 1j * w
    pid = omega**2 * (1.0 + INTEGRAL_RATIO * omega / s) + 2.0 * DAMPING * omega * s / (
        1.0 + s * dt / FILTER_PER_STEP
    )
    gain = np.abs(pid) / (w**2 * np.hypot(1.0, tau * w))
    if gain[-1] >= 1.0:
        raise RobotSpecError(
            f"{robot.xml_path.name}: the PID attitude loop at {omega:.4g} rad/s never crosses over"
        )
    at = np.argmax(gain < 1.0)  # the phase, unwrapped: the PID's, less the lag's and the delay's
    return float(np.angle(pid[at]) - np.arctan(tau * w[at]) - w[at] * delay)


def thrust_headroom(robot: Robot) -> np.ndarray:
    """Per actuator, its command's room on the nearer side of hover: min(u* - low, high - u*), at least
    a billionth of its range (Bryson's weight stays finite; a hover on a limit is refused on loading)."""
    room = np.minimum(robot.hover_thrust - robot.ctrl_low, robot.ctrl_high - robot.hover_thrust)
    return np.maximum(room, 1e-9 * (robot.ctrl_high - robot.ctrl_low))


def _closed_loop_seconds(settings: Mapping[str, object]) -> float:
    """The attitude loop's closed-loop time constant 1 / (zeta omega)."""
    return 1.0 / (DAMPING * float(settings["pid_attitude_bandwidth"]))


def _horizon(robot: Robot, settings: Mapping[str, object], time_constants: float) -> int:
    """Control steps covering `time_constants` closed-loop time constants, the motor lag and the latency."""
    seconds = time_constants * _closed_loop_seconds(settings) + float(np.max(robot.motor_tau))
    return max(1, round(seconds / robot.control_dt)) + robot.control_latency


def _mpc_samples(robot: Robot, settings: Mapping[str, object]) -> int:
    steps = SAMPLE_STEPS_PER_SECOND * robot.control_dt / int(settings["mpc_horizon"])
    return int(min(max(round(steps), MPC_SAMPLES[0]), MPC_SAMPLES[1]))


def _has_lag(robot: Robot) -> bool:
    return actuator_lag(robot) > 0


RULES: tuple[Rule, ...] = (
    # -- exploration ---------------------------------------------------------------------------------
    Rule(
        "explore_steps", "count", "steps", f"{EXPLORE_STEPS} control steps per episode (Table I)",
        lambda r, s: EXPLORE_STEPS,
    ),
    Rule(
        "explore_transitions", "count", "transitions",
        f"{PER_COEFFICIENT} per coefficient of each output's linear fit (12 states, the inputs, a constant)",
        lambda r, s: PER_COEFFICIENT * (12 + len(r.actuators) + 1),
    ),
    Rule(
        "exploration_sigma", "param", "N",
        "the Crazyflie's 10 mN scaled with the weight (params.scaled_defaults)",
        lambda r, s: r.param("exploration_sigma"),
    ),
    # -- PID (eqs. 7-9) -------------------------------------------------------------------------------
    Rule(
        "pid_lag_compensation", "switch", "",
        "on where the motors lag: the PID commands what brings each motor's thrust to its ask in a step",
        lambda r, s: bool(np.any(r.motor_tau > 0)),
    ),
    Rule(
        "pid_attitude_bandwidth", "number", "rad/s",
        f"{ATTITUDE_PER_STEP} rad per control step, lowered to keep a {math.degrees(PHASE_MARGIN):.0f} degree"
        " phase margin behind the motor lag and latency",
        lambda r, s: attitude_bandwidth(r, bool(s["pid_lag_compensation"])),
    ),
    Rule(
        "pid_altitude_bandwidth", "number", "rad/s",
        f"{ALTITUDE_PER_STEP} rad per control step, at most {ALTITUDE_RATIO:.3g} x the attitude bandwidth",
        lambda r, s: min(ALTITUDE_PER_STEP / r.control_dt, ALTITUDE_RATIO * float(s["pid_attitude_bandwidth"])),
    ),
    # -- LQR: Bryson's rule, the largest acceptable value of each state and input -------------------------
    Rule(
        "lqr_position", "number", "m", "length_scale (the hover's precision)",
        lambda r, s: r.param("length_scale"),
    ),
    Rule(
        "lqr_velocity", "number", "m/s", "sqrt(g L) / 4: L per falling time scale 4 sqrt(L / g)",
        lambda r, s: math.sqrt(r.gravity * r.param("length_scale")) / 4.0,
    ),
    Rule(
        "lqr_tilt", "number", "rad", "tilt_limit x 2 / pi (0.5 rad at 45 degrees)",
        lambda r, s: r.param("tilt_limit") * 2.0 / math.pi,
    ),
    Rule(
        "lqr_rate", "number", "rad/s", "1.5 per falling time scale 4 sqrt(L / g)",
        lambda r, s: 1.5 / (4.0 * math.sqrt(r.param("length_scale") / r.gravity)),
    ),
    Rule(
        "lqr_yaw_rate", "number", "rad/s", "lqr_tilt turned in a second",
        lambda r, s: float(s["lqr_tilt"]),
    ),
    Rule(
        "lqr_headroom", "number", "", "1: each actuator's full room min(u* - low, high - u*) from hover",
        lambda r, s: 1.0,
    ),
    # -- planners outside the MPC flight (a policy's labelling MPC, a grid's planners) --------------------
    Rule("planner", "name", "", f"{DEFAULT_PLANNER}", lambda r, s: DEFAULT_PLANNER),
    Rule("planner_samples", "count", "", f"{PLANNER_SAMPLES}", lambda r, s: PLANNER_SAMPLES),
    Rule(
        "planner_horizon", "count", "steps", "2 closed-loop time constants + motor lag + latency",
        lambda r, s: _horizon(r, s, 2.0),
    ),
    Rule(
        "planner_sigma", "number", "N", f"{PLANNER_SIGMA} x exploration_sigma",
        lambda r, s: PLANNER_SIGMA * float(s["exploration_sigma"]),
    ),
    Rule(
        "planner_correlation", "fraction", "", f"{CORRELATION}: a tilt held long enough to move",
        lambda r, s: CORRELATION,
    ),
    # -- the MPC flight -------------------------------------------------------------------------------
    Rule("mpc_planner", "name", "", f"{MPC_PLANNER}: reaches a steady thrust offset", lambda r, s: MPC_PLANNER),
    Rule(
        "mpc_horizon", "count", "steps", "1 closed-loop time constant + motor lag + latency (terminal cost beyond)",
        lambda r, s: _horizon(r, s, 1.0),
    ),
    Rule(
        "mpc_samples", "count", "",
        f"{SAMPLE_STEPS_PER_SECOND:.3g} model steps per second / horizon, in {MPC_SAMPLES[0]}..{MPC_SAMPLES[1]}",
        _mpc_samples,
    ),
    Rule(
        "mpc_sigma", "number", "N", f"{MPC_SIGMA} x exploration_sigma",
        lambda r, s: MPC_SIGMA * float(s["exploration_sigma"]),
    ),
    Rule("offset_free", "switch", "", "on", lambda r, s: True),
    Rule("terminal_cost", "switch", "", "on", lambda r, s: True),
    Rule("lqr_guide", "switch", "", "on", lambda r, s: True),
    Rule("iterations", "count", "rounds", "0 (iterations_<model> per model)", lambda r, s: 0, minimum=0),
    # -- models ---------------------------------------------------------------------------------------
    Rule(
        "history", "count", "steps", f"{HISTORY} with actuator lag (Lambert et al. 2019), else 0",
        lambda r, s: HISTORY if _has_lag(r) else 0, minimum=0,
    ),
    Rule("invariant_inputs", "switch", "", "on: no x, y, z, yaw inputs", lambda r, s: True),
    Rule(
        "oracle_physics_steps", "count", "steps", "the robot's own physics steps (exact)",
        lambda r, s: r.n_substeps,
    ),
)  # fmt: skip
ITERATION_PREFIX = "iterations_"


@functools.cache
def robot_settings(robot: Robot) -> RobotSettings:
    """Each of `RULES` for `robot`, an override from its `<custom>` section replacing the rule.

    Raises RobotSpecError for an override that is not what its setting takes (one whole number, a
    positive number, 0 or 1, or a name), given as a numeric where a name belongs or the other way.
    """
    texts = _custom_texts(robot.model())
    resolved: dict[str, object] = {}
    entries = []
    for rule in RULES:
        override = _override(robot, rule, texts)
        value = rule.derive(robot, resolved) if override is None else override
        resolved[rule.name] = value
        source = f"{DERIVED} ({rule.text})" if override is None else READ
        entries.append(Setting(rule.name, value, rule.unit, source))
    rounds = next(rule for rule in RULES if rule.name == "iterations")
    for name in sorted(n for n in robot.params if n.startswith(ITERATION_PREFIX)):
        value = _checked(robot, dataclasses.replace(rounds, name=name), robot.params[name])
        entries.append(Setting(name, value, rounds.unit, READ))
    return RobotSettings(robot.name, tuple(entries))


def _custom_texts(model: mujoco.MjModel) -> dict[str, str]:
    """Every `<custom><text>` of the model: name -> data."""
    texts = {}
    for i in range(model.ntext):
        start, size = model.text_adr[i], model.text_size[i]
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TEXT, i)
        texts[name] = bytes(model.text_data[start : start + size]).rstrip(b"\0").decode()
    return texts


def _override(robot: Robot, rule: Rule, texts: Mapping[str, str]) -> object | None:
    """The file's value for `rule` (checked), or None where the file leaves it out."""
    in_file = rule.name in robot.params and rule.name not in robot.defaulted
    if rule.kind == "param":
        return robot.param(rule.name) if in_file else None
    if rule.kind == "name":
        if in_file:
            _refuse(robot, "numeric", rule, "is a name: give it as <text name=... data=...>")
        return texts.get(rule.name)
    if rule.name in texts:
        _refuse(robot, "text", rule, "is a number: give it as <numeric name=... data=...>")
    return _checked(robot, rule, robot.params[rule.name]) if in_file else None


def _checked(robot: Robot, rule: Rule, values: tuple[float, ...]) -> float | int | bool:
    """One value of the kind `rule` takes, or RobotSpecError naming the key and the file."""
    if len(values) != 1 or not math.isfinite(values[0]):
        _refuse(robot, "numeric", rule, "needs one finite value", values)
    value = values[0]
    if rule.kind == "switch":
        if value not in (0.0, 1.0):
            _refuse(robot, "numeric", rule, "must be 0 (off) or 1 (on)", values)
        return bool(value)
    if rule.kind == "count":
        if value != round(value) or value < rule.minimum:
            _refuse(robot, "numeric", rule, f"must be a whole number >= {rule.minimum}", values)
        return int(value)
    if rule.kind == "fraction":
        if not 0 <= value < 1:
            _refuse(robot, "numeric", rule, "must lie in [0, 1)", values)
    elif not value > 0:
        _refuse(robot, "numeric", rule, "must be > 0", values)
    return float(value)


def _refuse(robot: Robot, element: str, rule: Rule, why: str, values: tuple[float, ...] = ()) -> None:
    got = f", got {list(values)}" if values else ""
    raise RobotSpecError(f"{robot.xml_path.name}: <{element} name={rule.name!r}> {why}{got}")
