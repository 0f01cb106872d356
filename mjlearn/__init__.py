"""mjlearn: learn the dynamics of small flying robots in MuJoCo and fly them with MPC."""

from mjlearn.sim.gl import select_backend as _select_backend

GL_BACKEND = _select_backend()  # must run before mujoco / dm_control are imported anywhere

__version__ = "0.1.0"
