"""The hover task's start spread, narrowed where the airframe's roll and pitch authority cannot recover it.

The task draws each start's velocity, attitude and body rates from normal noises scaled by the robot's
size (`params.scaled_defaults`), which assumes the Crazyflie's authority for its size. An airframe whose
actuators make little moment (Menagerie's cf2: 1e-5 N m, 0.42 rad/s^2 about roll and pitch, where the
Crazyflie makes 530) cannot stop such a start before it drifts out of the hover bound, whatever
controls it. Along one horizontal axis the small-angle chain x'' = g theta, theta'' = alpha u (|u| <= 1)
with the bound B has one time scale, t* = (B / (g alpha))^(1/4), and from it one scale per start
variable: velocity (B^3 g alpha)^(1/4), angle sqrt(B alpha / g), rate (B alpha^3 / g)^(1/4). The start's
difficulty D is the norm of the three noises over their scales. Where D exceeds MAX_DIFFICULTY the three
noises the file leaves out are scaled down together to it; a noise the file sets is kept.

MAX_DIFFICULTY is 0.15: at 0.2 the least peak any command sequence reaches (a linear program per start,
`scripts/hover_feasibility.py`) left none of 200 starts per axis beyond the bound, at 0.3 0.5-1 %, at
0.855 (cf2's scaled defaults) 30-35 %; the shipped robots' defaults lie at 0.006-0.04, untouched.
"""

from __future__ import annotations

import numpy as np

MAX_DIFFICULTY = 0.15  # a quarter below where an optimal controller loses its first starts (0.2)
START_NOISES = ("init_velocity_noise", "init_angle_noise", "init_rate_noise")
AXES = {"x (pitch)": (2, 1), "y (roll)": (3, 0)}  # (mixer row, inertia index) of a horizontal axis


def axis_authorities(mixer: np.ndarray, headroom: np.ndarray, inertia: np.ndarray) -> dict[str, float]:
    """rad/s^2 about pitch and roll: each the pure-moment thrust pattern (the mixer's pseudo-inverse
    column) scaled until an actuator meets its headroom from hover, over the axis's inertia."""
    inverse = np.linalg.pinv(mixer)
    authorities = {}
    for name, (row, axis) in AXES.items():
        pattern = inverse[:, row]
        moving = np.abs(pattern) > 1e-12 * np.abs(pattern).max()
        reach = float(np.min(headroom[moving] / np.abs(pattern[moving])))
        authorities[name] = abs(float(mixer[row] @ pattern)) * reach / float(inertia[axis])
    return authorities


def tilt_authority(mixer: np.ndarray, headroom: np.ndarray, inertia: np.ndarray) -> float:
    """rad/s^2: the smaller of pitch's and roll's authority."""
    return min(axis_authorities(mixer, headroom, inertia).values())


def start_scales(bound: float, gravity: float, authority: float) -> np.ndarray:
    """(velocity m/s, angle rad, rate rad/s): what the chain's time scale makes of the bound."""
    return np.array(
        [
            (bound**3 * gravity * authority) ** 0.25,
            (bound * authority / gravity) ** 0.5,
            (bound * authority**3 / gravity) ** 0.25,
        ]
    )


def start_difficulty(params: dict[str, tuple[float, ...]], gravity: float, authority: float) -> float:
    """The start noises' norm over their scales (module docstring)."""
    noises = np.array([params[key][0] for key in START_NOISES])
    return float(np.linalg.norm(noises / start_scales(params["hover_bound"][0], gravity, authority)))


def recoverable_start(
    params: dict[str, tuple[float, ...]], defaulted: set[str], gravity: float, authority: float
) -> tuple[dict[str, tuple[float, ...]], str]:
    """`params` with the defaulted start noises narrowed to MAX_DIFFICULTY, and a note saying so (""
    when nothing changed)."""
    difficulty = start_difficulty(params, gravity, authority)
    narrowed = [key for key in START_NOISES if key in defaulted]
    if difficulty <= MAX_DIFFICULTY or not narrowed:
        return params, ""
    factor = MAX_DIFFICULTY / difficulty
    out = dict(params)
    for key in narrowed:
        out[key] = tuple(v * factor for v in params[key])
    note = (
        f"narrowed x{factor:.3g} ({', '.join(narrowed)}): roll/pitch authority "
        f"{authority:.3g} rad/s^2 cannot recover the size-scaled spread within the hover bound "
        f"(difficulty {difficulty:.3g} > {MAX_DIFFICULTY}, robots.start_spread)"
    )
    return out, note
