"""Face-range looseness of a predictor's bounds, per bound, over random boxes.

Looseness of a lower bound on the face x_i = x_i_lo is
(min f - dlo) / (max f - min f), of an upper bound on x_i = x_i_hi
(dhi - max f) / (max f - min f): the bound's excess over the true face
range relative to the range's width. The face range is estimated from
below by dense sampling (uniform points and random vertices) refined by a
bounded local optimisation (L-BFGS-B) from the best samples: the estimate
lies inside the true range, so the looseness printed is at least the true
one. Any sampled value outside a bound is counted as a violation (must be 0).

Shared by bench/bench_certified.py and bench/bench_predictor.py; runs nothing.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import sympy as sp
from scipy.optimize import minimize

LOOSENESS_TARGET = 0.5
SAMPLES = 3000
REFINED = 1


def face_range(
    fn: Callable,
    lo: np.ndarray,
    hi: np.ndarray,
    rng: np.random.Generator,
    samples: int = SAMPLES,
    refined: int = REFINED,
) -> tuple:
    """An inner estimate (min, max) of ``fn`` over the box [lo, hi] (sampling + L-BFGS-B).

    ``samples`` uniform points and as many random vertices, the centre, then
    L-BFGS-B from the ``refined`` best of them for each end. Returns
    (min, max, sampled values).
    """
    d = lo.size
    uniform = rng.uniform(lo, hi, (samples, d))
    vertices = np.where(rng.random((samples, d)) < 0.5, lo, hi)
    points = np.vstack([uniform, vertices, 0.5 * (lo + hi)])
    values = np.broadcast_to(fn(*points.T), (points.shape[0],)).astype(float)
    bounds = list(zip(lo, hi, strict=True))
    ends = []
    for sign in (1.0, -1.0):
        best = sign * values.min() if sign > 0 else -values.max()
        for k in np.argsort(sign * values)[:refined]:
            result = minimize(
                lambda z, s=sign: s * float(fn(*z)), points[k], method="L-BFGS-B", bounds=bounds
            )
            if result.success or np.isfinite(result.fun):
                best = min(best, float(result.fun))
        ends.append(sign * best)
    return ends[0], ends[1], values


def rate_functions(model, functions: dict[str, Callable] | None = None) -> list[Callable]:
    """The model's rates lambdified over (states, inputs, parameters), tables as ``functions``."""
    symbols = (*model.states, *model.inputs, *model.parameters)
    modules = [functions, "numpy"] if functions else "numpy"
    return [sp.lambdify(symbols, rhs, modules) for rhs in model.rhs]


def looseness(
    model,
    paths: dict[str, Any],
    boxes: tuple,
    rng: np.random.Generator,
    *,
    tables: dict[str, Any] | None = None,
    functions: dict[str, Callable] | None = None,
    samples: int = SAMPLES,
    refined: int = REFINED,
) -> tuple[dict, dict]:
    """Per label and (state, side): the looseness over the boxes; and violations per label.

    Parameters
    ----------
    model : cdci_gen.Model
        The model the predictors were generated from.
    paths : dict
        Label -> generated module path, or a loaded predictor (its numpy
        ``bounds_rhs`` is used either way).
    boxes : tuple
        x_lo, x_hi, u_lo, u_hi, th_lo, th_hi, each (N, k).
    tables, functions : dict, optional
        The predictors' ``tables`` argument, and the same tables as numpy
        functions for lambdify.
    samples, refined : int
        As for :func:`face_range`.
    """
    from cdci_gen import load_predictor

    rates = rate_functions(model, functions)
    preds = {
        label: load_predictor(p, compile=False) if not hasattr(p, "bounds_rhs") else p
        for label, p in paths.items()
    }
    x_lo, x_hi, u_lo, u_hi, th_lo, th_hi = boxes
    bounds = {label: pred.bounds_rhs(*boxes, tables) for label, pred in preds.items()}
    lo = np.hstack([x_lo, u_lo, th_lo])
    hi = np.hstack([x_hi, u_hi, th_hi])
    result = {label: {} for label in paths}
    violations = dict.fromkeys(paths, 0)
    for i, state in enumerate(model.states):
        for side in ("lo", "hi"):
            ratios = {label: [] for label in paths}
            for b in range(lo.shape[0]):
                face_lo, face_hi = lo[b].copy(), hi[b].copy()
                face_lo[i] = face_hi[i] = (x_lo if side == "lo" else x_hi)[b, i]
                f_min, f_max, values = face_range(rates[i], face_lo, face_hi, rng, samples, refined)
                width = f_max - f_min
                for label, (dlo, dhi) in bounds.items():
                    if side == "lo":
                        violations[label] += int((values < dlo[b, i]).any() or f_min < dlo[b, i])
                        excess = f_min - dlo[b, i]
                    else:
                        violations[label] += int((values > dhi[b, i]).any() or f_max > dhi[b, i])
                        excess = dhi[b, i] - f_max
                    if width > 1e-12 * max(1.0, abs(f_max)):
                        ratios[label].append(excess / width)
            for label in paths:
                result[label][(state.name, side)] = np.array(ratios[label])
    return result, violations


def worst_p95(result: dict) -> dict[str, float]:
    """Per label: the largest p95 looseness over its bounds (0 where no range was wide)."""
    return {
        label: max((np.percentile(v, 95) for v in per.values() if v.size), default=0.0)
        for label, per in result.items()
    }


def print_looseness(
    title: str, result: dict, violations: dict, target: float | None = LOOSENESS_TARGET
) -> None:
    """Print median and p95 per bound and label, the worst p95 and the violations."""
    labels = list(result)
    print(f"   {title}")
    header = "".join(f"{label + ' median':>18s}{'p95':>9s}" for label in labels)
    print(f"   {'bound':16s}{header}")
    for key in result[labels[0]]:
        cells = ""
        for label in labels:
            values = result[label][key]
            if values.size:
                median, p95 = np.median(values), np.percentile(values, 95)
                cells += f"{median:18.3g}{p95:9.3g}"
            else:
                cells += f"{'(range 0)':>18s}{'':9s}"
        print(f"   d{key[0]}/dt {key[1]:8s}{cells}")
    worst = worst_p95(result)
    summary = ", ".join(f"{label}: worst p95 {worst[label]:.3g}" for label in labels)
    aim = f" (target p95 <= {target})" if target is not None else ""
    print(f"   {summary}; violations: {violations}{aim}")
