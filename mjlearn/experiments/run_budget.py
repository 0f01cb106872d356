"""A run's budget (`mjlearn run`, each cell of `study` and `compare`), checked as its config is made,
before anything is explored or fitted: every count in range (mjlearn.core.budgets.SIZE_LIMITS), and for a
resolved config the memory of each stage against what the machine has available: the exploration
data, the model's fit (its config's `memory_needs`), the planner's decisions, the policy's training
(its trainer's `memory_needs`) and the flights' records and video frames.
"""

from __future__ import annotations

from mjlearn.core.budgets import (
    Need,
    check_memory,
    check_sizes,
    data_need,
    flight_needs,
    flight_steps,
    planner_need,
)

# flight controllers that read no planner config (bptt: the MPC's horizon)
_NO_PLANNER = ("lqr", "pid", "position-pid", "sb3")


def check_run(config) -> None:
    """A RunConfig's sizes, and for a resolved one (every default filled) the memory of its stages.
    Raises ConfigError."""
    from mjlearn.sim.sensors import ObservationModel

    check_sizes(config)
    unresolved = (config.planner, config.explore_episodes, config.explore_steps, config.seconds)
    if any(value is None for value in unresolved):
        return  # not resolved: RunConfig.resolve() checks the run it resolves to
    robot = config.robot_spec()
    d = len(ObservationModel(config.obs).variables)
    rounds = config.iterations or 0  # None: the model's default rounds, resolved later (compare's cells)
    flights = rounds + config.eval_episodes  # training rounds', evaluation's
    video = (config.fps, config.width, config.height) if config.video else None
    exploration = data_need(
        "explore_episodes x explore_steps",
        f"{config.explore_episodes} x {config.explore_steps}",
        config.explore_episodes,
        config.explore_steps,
        d,
        "the exploration data",
    )
    # the last fit's transitions: the exploration's and every training round's flight
    rows = config.explore_episodes * config.explore_steps + rounds * flight_steps(
        config.seconds, robot.control_dt
    )
    needs = flight_needs(config.seconds, robot.control_dt, d, flights, video)
    check_memory([exploration, *needs, *_learning_needs(config, robot, d, rows)])


def _learning_needs(config, robot, d: int, rows: int) -> list[Need]:
    """The model's fit, the planner's decisions and the policy's training of a resolved RunConfig."""
    from mjlearn.models import MODELS, config_from_dict
    from mjlearn.mpc.dynamics import is_oracle

    needs, units = [], 0
    if not is_oracle(config.model):
        model = config_from_dict(MODELS[config.model], dict(config.model_options))
        needs, units = model.memory_needs(d, rows=rows), model.units_per_row
    if config.controller in _NO_PLANNER:
        return needs
    planner = config.planner_settings(robot)
    if config.controller == "mpc":
        return [*needs, planner_need(planner.samples, planner.horizon, d, units)]
    from mjlearn.policies import policy_configs

    network, trainer = policy_configs(config.controller, dict(config.policy_options))
    return [*needs, *trainer.memory_needs(network, d, units, planner.horizon)]
