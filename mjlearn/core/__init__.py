"""What every layer leans on and no layer owns: bounded reads and atomic writes of files (`fileio`),
the sizes and memory a request may claim before any work (`budgets`), and the torch device (`device`).

Nothing here imports mujoco or torch at import time, so the CLI can refuse bad input cheaply.
"""
