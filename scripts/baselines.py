"""stable-baselines3 baselines, one training run per seed, saved at several budgets of real transitions:

    python scripts/baselines.py --algorithm sac --robot crazyflie --seeds 1000-1004 \\
        --budgets 5000,10000,20000 --out runs/baselines

writes runs/baselines/sac_5000_seed1000.zip ... (and sac_seed1000.json: each checkpoint's transitions
and wall time), which `mjlearn study --robot crazyflie --model oracle --controller sb3 --sb3-policy
'runs/baselines/sac_5000_seed{seed}.zip' --seeds 1000-1004` flies on each seed's held-out starts.
The logic and the settings' sources: mjlearn.experiments.baselines, mjlearn.policies.sb3_baselines;
the curve they make: docs/sample-efficiency.md. Exits 2 on bad input before any training.
"""

from __future__ import annotations

import argparse
import sys

import mjlearn  # noqa: F401  (settles MUJOCO_GL first)
from mjlearn.errors import MjlearnError


def arguments(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algorithm", required=True, choices=("sac", "ppo", "mbpo"))
    parser.add_argument("--robot", default="crazyflie")
    parser.add_argument("--task", default="hover")
    parser.add_argument("--seeds", default="1000-1004", help="as study's --seeds (default: %(default)s)")
    parser.add_argument("--budgets", default="5000,10000,20000", help="real transitions, comma-separated")
    parser.add_argument("--refit-every", type=int, default=500, help="mbpo: real steps between refits")
    parser.add_argument("--rollout-length", type=int, default=1, help="mbpo: model steps a branch")
    parser.add_argument("--rollouts-per-step", type=int, default=20, help="mbpo: branches per real step")
    parser.add_argument("--updates-per-step", type=int, default=10, help="mbpo: SAC updates per real step")
    parser.add_argument(
        "--reward",
        default="survival",
        choices=("survival", "dense"),
        help="the learner's reward: the dense reward's survival form or the dense form (default: %(default)s)",
    )
    parser.add_argument("--out", default="runs/baselines")
    return parser.parse_args(argv)


def main(argv: list[str]) -> int:
    from mjlearn.experiments.baselines import BaselineConfig, train_baseline
    from mjlearn.experiments.protocol import parse_seeds

    args = arguments(argv)
    try:
        budgets = tuple(int(b) for b in args.budgets.split(","))
        configs = [
            BaselineConfig(
                args.algorithm,
                args.robot,
                args.task,
                seed,
                budgets,
                args.refit_every,
                args.rollout_length,
                args.rollouts_per_step,
                args.updates_per_step,
                args.reward,
            )
            for seed in parse_seeds(args.seeds)
        ]
        for config in configs:
            config.run_config()  # the robot and task exist, before any training
    except (MjlearnError, ValueError) as error:
        print(f"baselines: error: {error}", file=sys.stderr)
        return 2
    for config in configs:
        train_baseline(config, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
