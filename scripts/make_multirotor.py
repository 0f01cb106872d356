"""Write a generated multirotor MJCF: `python scripts/make_multirotor.py OUT.xml [--rotors 6] [--mass 0.3] ...`.

A thin wrapper of mjlearn.robots.family (the rules are in its docstring); the file it writes loads
with `--robot OUT.xml` in every verb. Prints the loaded robot's mass, hover thrust and size, or one
line and exit 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import mjlearn  # noqa: F401  (settles MUJOCO_GL first)
from mjlearn.errors import EXIT_ENVIRONMENT, MjlearnError
from mjlearn.robots import load_robot
from mjlearn.robots.family import LAYOUTS, Airframe, mjcf


def parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="the .xml file to write (its stem names the robot)")
    parser.add_argument("--rotors", type=int, default=4, help="an even number >= 4 (default 4)")
    parser.add_argument("--layout", choices=LAYOUTS, default="x", help="x or plus (default x)")
    parser.add_argument("--mass", type=float, default=0.3, help="kg (default 0.3)")
    parser.add_argument("--arm", type=float, default=0.1, help="metres, centre to rotor (default 0.1)")
    parser.add_argument(
        "--inertia",
        type=float,
        nargs=3,
        metavar=("IXX", "IYY", "IZZ"),
        help="kg m^2 (default: from mass, arm)",
    )
    parser.add_argument("--thrust-to-weight", type=float, default=2.0, help="default 2.0")
    parser.add_argument("--motor-tau", type=float, default=0.0, help="s, first-order motor lag (default 0)")
    parser.add_argument("--control-dt", type=float, default=0.02, help="s per control step (default 0.02)")
    parser.add_argument("--yaw-coefficient", type=float, help="m, yaw torque per newton (default 0.1 arm)")
    return parser.parse_args(argv)


def main(argv: list[str]) -> int:
    args = parse(argv)
    try:
        frame = Airframe(
            name=args.out.stem,
            rotors=args.rotors,
            layout=args.layout,
            mass=args.mass,
            arm=args.arm,
            inertia=tuple(args.inertia) if args.inertia else None,
            thrust_to_weight=args.thrust_to_weight,
            motor_tau=args.motor_tau,
            control_dt=args.control_dt,
            yaw_coefficient=args.yaw_coefficient,
        )
        args.out.write_text(mjcf(frame))
        robot = load_robot(args.out)
    except MjlearnError as error:
        print(f"make_multirotor: {error}", file=sys.stderr)
        return error.exit_code
    except OSError as error:
        print(f"make_multirotor: cannot write {args.out}: {error.strerror}", file=sys.stderr)
        return EXIT_ENVIRONMENT
    print(
        f"{args.out}: {robot.nu} rotors, {robot.mass:g} kg, hover {robot.hover_thrust.mean():.4g} N per "
        f"rotor, size {robot.size:.3g} m, control step {robot.control_dt:g} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
