"""How often can any controller keep a robot's hover within its bound? `python scripts/hover_feasibility.py ROBOT`.

A bound from the physics alone, for one horizontal axis at a time: the small-angle chain x'' = g theta,
theta'' = alpha u with |u| <= 1, alpha the angular acceleration the actuators' headroom from hover makes
about that axis (along the thrust pattern of a pure moment), the command held over each control
period. For each start drawn as the hover task draws it (velocity, angle and rate normal with the
robot's init noises; the position offset left at zero, which only helps), a linear program finds the
least peak |x| any command sequence reaches before coming to rest within the flight. A start whose
least peak exceeds the robot's `hover_bound` fails under every controller (the task's distance is 3-D,
so at least as large). Prints, per axis, the share of such starts, and what it implies: a flight
fails with at least 1 - (1 - q_x)(1 - q_y), a seed of K held-out flights succeeds with at most
((1 - q_x)(1 - q_y))^K.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import scipy.linalg
import scipy.optimize

import mjlearn  # noqa: F401  (settles MUJOCO_GL first)
from mjlearn.errors import MjlearnError
from mjlearn.robots import load_robot
from mjlearn.robots.settings import thrust_headroom
from mjlearn.robots.start_spread import AXES, axis_authorities


def axis_authority(robot, name: str) -> float:
    """rad/s^2 about one axis (`start_spread.AXES`), as the start spread rule measures it."""
    return axis_authorities(robot.mixer, thrust_headroom(robot), robot.inertia)[name]


def least_peaks(alpha: float, g: float, dt: float, steps: int, starts: np.ndarray) -> np.ndarray:
    """(n,) the least peak |x| over `steps` control periods from each start [x, v, theta, omega]."""
    continuous = np.zeros((5, 5))
    continuous[0, 1], continuous[1, 2], continuous[2, 3], continuous[3, 4] = 1.0, g, 1.0, alpha
    held = scipy.linalg.expm(continuous * dt)  # zero-order hold of u over a period
    a, b = held[:4, :4], held[:4, 4]
    powers = [np.eye(4)]
    for _ in range(steps):
        powers.append(a @ powers[-1])
    reach = np.array(
        [
            [(powers[k - 1 - j] @ b) if j < k else np.zeros(4) for j in range(steps)]
            for k in range(1, steps + 1)
        ]
    )
    positions = reach[:, :, 0]  # x_k = (A^k s0)_0 + sum_j positions[k-1, j] u_j
    cost = np.r_[np.zeros(steps), 1.0]
    bound_rows = np.block([[positions, -np.ones((steps, 1))], [-positions, -np.ones((steps, 1))]])
    rest_rows = np.c_[reach[-1, :, 1:].T, np.zeros(3)]  # v, theta, omega zero at the end
    peaks = []
    for start in starts:
        free = np.array([(powers[k] @ start)[0] for k in range(1, steps + 1)])
        solved = scipy.optimize.linprog(
            cost,
            A_ub=bound_rows,
            b_ub=np.r_[-free, free],
            A_eq=rest_rows,
            b_eq=-(powers[steps] @ start)[1:],
            bounds=[(-1.0, 1.0)] * steps + [(0.0, None)],
            method="highs",
        )
        peaks.append(solved.x[-1] if solved.success else np.inf)
    return np.array(peaks)


def infeasible_shares(robot, samples: int, seconds: float, seed: int) -> dict[str, float]:
    """Per axis, the share of the task's starts whose least peak exceeds the hover bound."""
    rng = np.random.default_rng(seed)
    spread = [0.0, *(robot.param(f"init_{kind}_noise") for kind in ("velocity", "angle", "rate"))]
    steps = round(seconds / robot.control_dt)
    shares = {}
    for name in AXES:
        alpha = axis_authority(robot, name)
        starts = rng.normal(0.0, spread, (samples, 4))  # symmetric: the tilt's sign convention is moot
        peaks = least_peaks(alpha, robot.gravity, robot.control_dt, steps, starts)
        shares[name] = float(np.mean(peaks > robot.param("hover_bound")))
    return shares


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("robot", help="robot name or MJCF path")
    parser.add_argument("--samples", type=int, default=300, help="starts drawn per axis (default 300)")
    parser.add_argument("--seconds", type=float, default=4.0, help="time to come to rest (default 4)")
    parser.add_argument("--flights", type=int, default=3, help="held-out flights per seed (default 3)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        robot = load_robot(args.robot)
    except MjlearnError as error:
        print(f"hover_feasibility: {error}", file=sys.stderr)
        return error.exit_code
    shares = infeasible_shares(robot, args.samples, args.seconds, args.seed)
    for name in AXES:
        alpha = axis_authority(robot, name)
        print(
            f"{robot.name} {name}: authority {alpha:.4g} rad/s^2, {shares[name]:.3f} of starts beyond the bound"
        )
    kept = np.prod([1.0 - q for q in shares.values()])
    print(
        f"any controller: a flight fails with >= {1.0 - kept:.3f}, a seed of {args.flights} flights succeeds "
        f"with <= {kept**args.flights:.3f} (n = {args.samples} starts per axis)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
