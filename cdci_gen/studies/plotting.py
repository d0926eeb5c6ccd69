"""What the studies' figures share (matplotlib, Agg backend)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

DPI = 110
"""Resolution of every study figure (dots per inch)."""


def save_figure(fig: plt.Figure, path: Path, **margins: float) -> Path:
    """Save with fixed margins (a layout engine would draw the figure twice); close it.

    ``margins`` are ``subplots_adjust`` arguments over the defaults left 0.1,
    right 0.97, top 0.95, bottom 0.06. Returns ``path``.
    """
    fig.subplots_adjust(**{"left": 0.1, "right": 0.97, "top": 0.95, "bottom": 0.06, **margins})
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


SCALE_QUANTILE = 0.99
"""Error panels' y-scale covers this quantile of the bounds' magnitudes (times 1.25):
the start-up box (the railway's ±10 m at t = 0, 20 times the steady width of
the slope) is marked as off scale instead of setting the scale."""


def robust_limit(bounds: Sequence[np.ndarray]) -> float | None:
    """A symmetric y-limit from the bounds' quantile, None when nothing lies beyond it."""
    magnitudes = np.concatenate([np.abs(b) for b in bounds])
    finite = magnitudes[np.isfinite(magnitudes)]
    if finite.size == 0:
        return None
    limit = 1.25 * float(np.quantile(finite, SCALE_QUANTILE))
    return limit if limit > 0 and finite.max() > limit else None


def mark_off_scale(ax, lower: np.ndarray, upper: np.ndarray, times: np.ndarray,
                    limit: float) -> None:
    """Say in the panel what its y-limit cuts off (the start-up box)."""
    beyond = (np.abs(lower) > limit) | (np.abs(upper) > limit)
    if not beyond.any():
        return
    largest = float(np.nanmax(np.maximum(np.abs(lower), np.abs(upper))))
    ax.annotate(
        f"off scale: up to ±{largest:.3g} until t = {times[beyond].max():g} s (start-up)",
        xy=(0.01, 0.97), xycoords="axes fraction", ha="left", va="top", fontsize=7,
    )
