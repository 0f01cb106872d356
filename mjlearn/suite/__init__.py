"""dm_control tasks for every robot: `load(robot, task)` mirrors `dm_control.suite.load`."""

from __future__ import annotations

from mjlearn.errors import UnknownNameError
from mjlearn.robots import Robot, available_robots, load_robot
from mjlearn.suite.flyer import PRIVILEGED_OBSERVATIONS, TASKS, Environment, FlyerTask, Physics

ALL_TASKS: tuple[tuple[str, str], ...] = tuple(
    (robot, task) for robot in available_robots() for task in sorted(TASKS)
)


def load(
    robot: str, task: str, task_kwargs: dict | None = None, environment_kwargs: dict | None = None
) -> Environment:
    """An Environment for `robot` (name or MJCF path) on `task`; seed with task_kwargs={"random": seed}."""
    from mjlearn.suite.flyer import make_environment

    if task not in TASKS:
        raise UnknownNameError("task", task, TASKS)
    return make_environment(load_robot(robot), task, task_kwargs, environment_kwargs)


def task_inputs(robot: Robot, task: str, options: dict, steps: int) -> dict:
    """What `evaluation.flight_metrics` and the flight plot need of a task beyond the flight, for a
    flight of `steps` states (FlyerTask.metric_inputs: a track task's reference path; nothing for a
    hover; a disturb task's push time is an episode's draw, so this gives none for it)."""
    if task not in TASKS:
        raise UnknownNameError("task", task, TASKS)
    if task == "disturb":
        return {}
    return TASKS[task](robot, **options).metric_inputs(steps)


__all__ = [
    "ALL_TASKS",
    "PRIVILEGED_OBSERVATIONS",
    "TASKS",
    "Environment",
    "FlyerTask",
    "Physics",
    "load",
    "task_inputs",
]
