"""Tolerances from floating-point epsilon and the magnitudes involved, never from one CPU's result.

Different CPUs (and BLAS kernels) round sums in different orders, so a test may only assume the
standard bounds: a sum of n terms computed in floating point is off by at most n eps sum |term|
(Higham's gamma_n), a product of a few roundings by a few eps of its magnitude.
"""

from __future__ import annotations

import numpy as np

EPS = float(np.finfo(np.float64).eps)  # 2.2e-16
EPS32 = float(np.finfo(np.float32).eps)  # 1.2e-7

# NMSE (error^2 / spread^2 of the true change) of a model that is exact but for rounding: an rms
# error of 1e6 eps of the change leaves room for least squares' condition number (1e2-1e4 on these
# systems) times open-loop steps, and is 1e8 times below any real modelling error (>= 1e-4 here)
EXACT_NMSE = (1e6 * EPS) ** 2  # 4.9e-20


def sum_rounding(magnitude: object, terms: int, eps: float = EPS) -> float:
    """Bound on the rounding of a float sum of `terms` terms whose absolute values add up to at most
    `magnitude` (an array: its largest entry)."""
    return terms * eps * float(np.max(np.abs(np.asarray(magnitude, dtype=float))))
