"""PETS with mbrl-lib as a client of mjlearn's environment, on each seed's exploration data:

    python scripts/pets.py --robot crazyflie --seeds 1000-1004 --out runs/pets

For each seed: the exploration `mjlearn run` of that seed flies (the data its MPC gets: 1500 transitions
on the Crazyflie), mbrl-lib's PETS model (a 5-member GaussianMLP ensemble, 4 x 200 SiLU, trained on
the deltas, normalised inputs; docs/clients.md) fitted to it in normalised actions, and mbrl-lib's
CEM agent flying `mjlearn/<Robot>HoverNorm-v0` from the seed's held-out evaluation starts (the starts
`mjlearn study` flies that seed's MPC from). The planner scores sequences by the dense reward's
survival form (`mjlearn.gym.rewards`: the MPC objective's cost as 1 - cost / crash cost a step flown)
on the model's predictions, with the task's termination: mbrl-lib scores nothing after a predicted
termination, so the dense form (minus a cost) would make a predicted crash the cheapest plan.
Writes `{out}/seed{seed}.json` (each flight) and `{out}/results.json` (the row scripts/sample_efficiency.py
reads: seeds succeeded, position RMS, time aloft, decision time). Exits 2 on bad input before any work.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import mjlearn  # noqa: F401  (settles MUJOCO_GL first)
from mjlearn.errors import MjlearnError


def arguments(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="crazyflie")
    parser.add_argument("--seeds", default="1000-1004", help="as study's --seeds (default: %(default)s)")
    parser.add_argument("--population", type=int, default=350, help="CEM samples (the issue's peer: 350)")
    parser.add_argument("--iterations", type=int, default=5, help="CEM iterations")
    parser.add_argument("--particles", type=int, default=20, help="particles a sequence (a multiple of 5)")
    parser.add_argument("--horizon", type=int, default=None, help="steps (default: the MPC's horizon)")
    parser.add_argument("--epochs", type=int, default=50, help="ensemble training epochs")
    parser.add_argument("--eval-episodes", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=None, help="flight length (default: the episode)")
    parser.add_argument("--out", default="runs/pets")
    return parser.parse_args(argv)


def fit_ensemble(data, scale, epochs: int, seed: int):
    """mbrl-lib's PETS ensemble (docs/clients.md) on `data`'s transitions in normalised actions."""
    import mbrl.models
    import mbrl.util.common
    import omegaconf
    from mbrl.util.replay_buffer import ReplayBuffer

    obs, thrust, next_obs = data.transitions("observations")
    actions = (thrust - scale.hover) / scale.half_width
    buffer = ReplayBuffer(len(obs), (12,), (actions.shape[1],), rng=np.random.default_rng(seed))
    for row in zip(obs, actions, next_obs):
        buffer.add(*row, 0.0, False, False)
    cfg = omegaconf.OmegaConf.create(
        {
            "dynamics_model": {
                "_target_": "mbrl.models.GaussianMLP",
                "_recursive_": False,
                "device": "cpu",
                "num_layers": 4,
                "ensemble_size": 5,
                "hid_size": 200,
                "deterministic": False,
                "propagation_method": "random_model",
                "activation_fn_cfg": {"_target_": "torch.nn.SiLU"},
            },
            "algorithm": {"learned_rewards": False, "target_is_delta": True, "normalize": True},
            "overrides": {},
        }
    )
    model = mbrl.util.common.create_one_dim_tr_model(cfg, (12,), (actions.shape[1],))
    model.update_normalizer(buffer.get_all())
    train, validation = mbrl.util.common.get_basic_buffer_iterators(
        buffer, 256, 0.15, ensemble_size=5, shuffle_each_epoch=True
    )
    mbrl.models.ModelTrainer(model, optim_lr=1e-3, weight_decay=5e-5).train(
        train, validation, num_epochs=epochs
    )
    return model


def make_agent(model, env, args, horizon: int, seed: int):
    """mbrl-lib's CEM agent on `model`, scoring by the survival reward and the task's termination."""
    import mbrl.models
    import mbrl.planning
    import omegaconf
    import torch

    from mjlearn.gym.rewards import DenseReward
    from mjlearn.suite.flyer import termination_codes

    robot, target = env.unwrapped.robot, env.unwrapped.dm_env.task.target
    reward_of = DenseReward(robot, "hover", target, survival=True)
    scale = env.unwrapped._scale
    hover, width, low, high = (
        torch.as_tensor(np.asarray(v, dtype=np.float64))
        for v in (scale.hover, scale.half_width, robot.ctrl_low, robot.ctrl_high)
    )

    def ended(action, next_obs):
        return torch.as_tensor(termination_codes(next_obs.numpy(), robot, target) != 0).view(-1, 1)

    def reward(action, next_obs):
        thrust = torch.minimum(torch.maximum(hover + action.double() * width, low), high)
        cost = reward_of.objective.per_step(next_obs.double()[:, None], thrust[:, None]).view(-1, 1)
        return (1.0 - cost / reward_of.crash_cost).float()

    generator = torch.Generator().manual_seed(seed)
    model_env = mbrl.models.ModelEnv(env, model, ended, reward, generator=generator)
    optimizer = {
        "_target_": "mbrl.planning.CEMOptimizer",
        "num_iterations": args.iterations,
        "elite_ratio": 0.1,
        "population_size": args.population,
        "alpha": 0.1,
        "device": "cpu",
        "lower_bound": "???",
        "upper_bound": "???",
        "return_mean_elites": True,
        "clipped_normal": False,
    }
    config = {
        "_target_": "mbrl.planning.TrajectoryOptimizerAgent",
        "_recursive_": False,
        "action_lb": env.action_space.low.tolist(),
        "action_ub": env.action_space.high.tolist(),
        "planning_horizon": horizon,
        "replan_freq": 1,
        "verbose": False,
        "optimizer_cfg": optimizer,
    }
    return mbrl.planning.create_trajectory_optim_agent_for_model(
        model_env, omegaconf.OmegaConf.create(config), num_particles=args.particles
    )


def fly(agent, env, task_seed: int, bound: float) -> dict:
    """One flight from the start of `task_seed`: RMS and largest distance from the target, time aloft."""
    observation, _ = env.reset(seed=int(task_seed))
    agent.reset()
    target = env.unwrapped.dm_env.task.target
    errors, decisions, done = [], [], False
    while not done:
        started = time.perf_counter()
        action = agent.act(observation)
        decisions.append(time.perf_counter() - started)
        observation, _, terminated, truncated, info = env.step(action.astype(np.float32))
        errors.append(float(np.linalg.norm(env.unwrapped.true_state()[0:3] - target)))
        done = terminated or truncated
    errors = np.asarray(errors)
    return {
        "seconds_aloft": info["time"],
        "end_reason": info.get("end_reason"),
        "pos_rms_m": float(np.sqrt(np.mean(errors**2))),
        "max_m": float(errors.max()),
        "success": bool(truncated and errors.max() <= bound),
        "decision_ms_median": 1000 * float(np.median(decisions)),
    }


def run_seed(seed: int, args, out: Path) -> dict:
    """Explore, fit, and fly one seed's evaluation flights; writes and returns its record."""
    import gymnasium
    import torch

    import mjlearn.gym  # noqa: F401  (registers the ids)
    from mjlearn.experiments.config import RunConfig
    from mjlearn.experiments.run import _explore
    from mjlearn.experiments.seeds import run_seeds
    from mjlearn.gym import env_id

    torch.manual_seed(seed)
    run = RunConfig(robot=args.robot, seed=seed, video=False, eval_episodes=args.eval_episodes).resolve()
    seed_dir = out / f"seed{seed}"
    seed_dir.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    data = _explore(run, seed_dir, False, lambda text: None)
    kwargs = {} if args.seconds is None else {"time_limit": args.seconds}
    env = gymnasium.make(env_id(args.robot, "hover", normalized=True), observation_keys=("state",), **kwargs)
    model = fit_ensemble(data, env.unwrapped._scale, args.epochs, seed)
    horizon = args.horizon or int(dict(run.planner_options)["horizon"])
    agent = make_agent(model, env, args, horizon, seed)
    bound = env.unwrapped.robot.param("hover_bound")
    seeds = run_seeds(seed, run.explore_episodes, 0, run.eval_episodes).evaluation
    flights = [fly(agent, env, task_seed, bound) for task_seed, _, _ in seeds]
    record = {"seed": seed, "transitions": data.n_transitions, "horizon": horizon, "flights": flights}
    record["wall_s"] = time.perf_counter() - started
    (out / f"seed{seed}.json").write_text(json.dumps(record, indent=1))
    print(
        f"pets seed {seed}: {[round(f['seconds_aloft'], 2) for f in flights]} s aloft, {record['wall_s']:.0f} s"
    )
    return record


def summary(records: list[dict]) -> dict:
    """The study-like row of results.json: seeds whose every flight succeeded, first flights' medians."""
    successes = [r for r in records if all(f["success"] for f in r["flights"])]
    rms = [r["flights"][0]["pos_rms_m"] for r in successes]

    def median(values):
        return None if not values else float(np.median(values))

    return {
        "rows": [
            {
                "success": len(successes),
                "n": len(records),
                "pos_rms_m": {"median": median(rms)},
                "seconds_aloft": {"median": median([r["flights"][0]["seconds_aloft"] for r in records])},
                "decision_ms_median": {
                    "median": median([r["flights"][0]["decision_ms_median"] for r in records])
                },
            }
        ]
    }


def main(argv: list[str]) -> int:
    from mjlearn.experiments.protocol import parse_seeds
    from mjlearn.robots import load_robot

    args = arguments(argv)
    try:
        seeds = parse_seeds(args.seeds)
        load_robot(args.robot)
        if args.particles % 5 or min(args.population, args.iterations, args.particles, args.epochs) < 1:
            raise ValueError("population, iterations, epochs >= 1 and particles a positive multiple of 5")
    except (MjlearnError, ValueError) as error:
        print(f"pets: error: {error}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    records = [run_seed(seed, args, out) for seed in seeds]
    (out / "results.json").write_text(json.dumps(summary(records), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
