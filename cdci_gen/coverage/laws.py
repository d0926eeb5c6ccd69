"""Sensor error laws whose reported interval fails at exactly its stated risk.

A reading of a quantity ``x`` is reported as the window ``[y - h, y + h]``
around ``y = x + e``; it misses the truth when ``|e| > h``. Each law draws
``e`` so that ``P(|e| > h) = r``, the risk the reading states, exactly (up to
floating point):

- ``uniform``: ``e`` uniform over ``[-h / (1 - r), h / (1 - r)]``, a window
  wider than the reported one by the factor ``1 / (1 - r)``;
- ``gaussian``: ``e ~ N(0, s^2)`` with ``h`` the two-sided quantile of the
  stated confidence, ``h = s * z(1 - r/2)``;
- ``student``: Student's t with :data:`STUDENT_DF` degrees of freedom, heavy
  tailed, scaled the same way;
- ``skew``: ``e = -h + E``, ``E`` exponential with ``P(E > 2 h) = r``: the
  reading never lies below ``x - h``, so every failure falls on the same
  side (above the truth) and failures of several sensors are aligned.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from cdci_gen.errors import ScenarioError

LAWS = ("uniform", "gaussian", "student", "skew")
"""The error laws a coverage campaign can draw from."""

STUDENT_DF = 3
"""Degrees of freedom of the heavy-tailed law (finite variance, heavy tails)."""


def check_law(law: str, risk: float) -> None:
    """Raise :class:`ScenarioError` unless ``law`` is known and ``0 < risk < 1``."""
    if law not in LAWS:
        raise ScenarioError(f"unknown error law '{law}' (choose from {', '.join(LAWS)})")
    if not (isinstance(risk, float | int) and 0.0 < float(risk) < 1.0):
        raise ScenarioError(f"per-reading risk {risk!r} is not in (0, 1)")


def draw_errors(
    rng: np.random.Generator, law: str, half: float, risk: float, size: int
) -> np.ndarray:
    """Errors ``e`` of ``size`` readings with ``P(|e| > half) = risk`` exactly.

    Parameters
    ----------
    rng : numpy.random.Generator
        The run's generator.
    law : str
        One of :data:`LAWS`.
    half : float
        Half-width of the reported window (the quantity's unit), > 0.
    risk : float
        The risk each reading states, in (0, 1).
    size : int
        How many errors.

    Returns
    -------
    ndarray, shape (size,)
        In the quantity's unit.
    """
    check_law(law, risk)
    if law == "uniform":
        wide = half / (1.0 - risk)
        return rng.uniform(-wide, wide, size=size)
    if law == "gaussian":
        return rng.standard_normal(size) * (half / _two_sided_quantile(law, float(risk)))
    if law == "student":
        scale = half / _two_sided_quantile(law, float(risk))
        return rng.standard_t(STUDENT_DF, size) * scale
    mean = 2.0 * half / math.log(1.0 / risk)
    return rng.exponential(mean, size) - half


@lru_cache(maxsize=64)
def _two_sided_quantile(law: str, risk: float) -> float:
    """The law's ``isf(risk / 2)``, once per campaign (scipy's call costs ~0.5 ms, a run's
    five channels as much as its lockstep); scipy.stats imported here, not with the module
    (a uniform or skewed simulation never needs it)."""
    from scipy.stats import norm
    from scipy.stats import t as student_t

    if law == "gaussian":
        return float(norm.isf(risk / 2.0))
    return float(student_t.isf(risk / 2.0, STUDENT_DF))


def miss_probability(law: str, half: float, risk: float) -> float:
    """``P(|e| > half)`` under the law, computed from its distribution (a check of the scaling)."""
    from scipy.stats import norm
    from scipy.stats import t as student_t

    check_law(law, risk)
    if law == "uniform":
        return 1.0 - half / (half / (1.0 - risk))
    if law == "gaussian":
        return 2.0 * float(norm.sf(float(norm.isf(risk / 2.0))))
    if law == "student":
        return 2.0 * float(student_t.sf(float(student_t.isf(risk / 2.0, STUDENT_DF)), STUDENT_DF))
    return math.exp(-2.0 * half / (2.0 * half / math.log(1.0 / risk)))
