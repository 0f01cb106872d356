"""Wall time of the default `mjlearn run` per robot."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from mjlearn.experiments.config import RunConfig
from mjlearn.experiments.run import run_experiment


def run_s(quick: bool = False, robots: tuple[str, ...] = ("ionocraft", "crazyflie")) -> dict:
    """Seconds of the default full stack per robot (quick: a 1 s flight without video)."""
    results = {}
    for robot in robots:
        config = RunConfig(robot=robot)
        if quick:
            config = RunConfig(robot=robot, seconds=1.0 if robot == "crazyflie" else 0.2, video=False)
        with tempfile.TemporaryDirectory() as folder:
            start = time.perf_counter()
            metrics = run_experiment(config, Path(folder))
            results[robot] = {
                "seconds": time.perf_counter() - start,
                "flight_seconds": config.resolve().seconds,
                "success": bool(metrics["success"]),
                "video": config.video,
            }
    return results
