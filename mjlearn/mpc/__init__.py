"""Model-predictive control: the dynamics a planner predicts through (`dynamics`: a fitted model, the
MuJoCo oracle, delay and offset-free wrappers), the sampling planners (`planners`), and the controller
that asks a planner for each decision (`controller`). The costs they minimise are the task's
(`mjlearn.suite.objectives`), shared with the LQR, the policies and the gymnasium rewards.

This `__init__` imports nothing, so that `mpc.dynamics` (which the LQR flies through) loads without
the planners.
"""
