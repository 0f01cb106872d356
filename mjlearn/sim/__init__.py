"""The only code that steps physics: the control loop and its callbacks (`loop`), the recorder that
turns flights into datasets, batched open-loop episodes through `mujoco.rollout`, the sensor and
attitude-filter models a controller sees the robot through, linearisation by finite differences, and
rendering (with the GL backend choice in `gl`).

This `__init__` imports nothing: `mjlearn.sim.gl` must be importable before mujoco is.
"""
