"""Test-session setup shared by every test module."""

import mjlearn  # noqa: F401  (first: settles MUJOCO_GL before any test module imports mujoco)
