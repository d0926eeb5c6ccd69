"""Benchmark: the compiled certified strategy "centered" against what it replaces.

Prints, each beside a baseline measured in the same run:

1. the trailer chain (models/trailer_chain.py: 4 states, interval
   parameters, non-monotone products of cosines and sines of neighbouring
   headings, beyond analytic candidates): generation time, then
   ``propagate`` per simulated second (CPU time) with the run-time
   branch-and-bound (``--methods monotone,extension,analytic,optimize,enclosure``,
   Python path: the previous default; priced per evaluation of its bounds
   times the compiled path's evaluations for a second, as its own
   integration of a second takes hours) and with ``centered`` (its Python
   path over 0.1 s, x10; compiled over 1 s); target under 1 ms per
   simulated second compiled;
2. face-range looseness, per bound (state and side), median and p95 over
   random boxes, for the chain and the single-track car
   (models/single_track.py: the switched model, and ``dynamic_model``, the
   rates it has above the switching speed), before (the previous default
   order) and after (the default order with ``centered``). Target: p95 <= 0.5
   on every bound of the single-track car.

Looseness of a lower bound on the face x_i = x_i_lo is
(min f - dlo) / (max f - min f), of an upper bound on x_i = x_i_hi
(dhi - max f) / (max f - min f): the bound's excess over the true face
range relative to the range's width. The face range is estimated from
below by dense sampling (uniform points and random vertices) refined by a
bounded local optimisation (L-BFGS-B) from the best samples: the estimate
lies inside the true range, so the looseness printed is at least the true
one. Any sampled value outside a bound is counted as a violation (must be 0)
(bench/looseness.py; the boxes are bench/model_boxes.py's).

Run: ``python bench/bench_certified.py [--boxes N] [--skip-chain] [--skip-looseness]``
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import numpy as np

from _common import per_call, process_cpu, timed, wall
from looseness import looseness, print_looseness
from model_boxes import CHAIN_BOX, car_boxes, chain_boxes

ROOT = Path(__file__).resolve().parents[1]
BEFORE = ("monotone", "extension", "analytic", "optimize", "enclosure")
PROPAGATE_TARGET = 1e-3
#: Simulated seconds the slow baselines propagate over (scaled to one second).
SHORT_SPANS = {"python": 0.1}

def load(name: str):
    from cdci_gen.model.loading import load_model_file

    return load_model_file(ROOT / "models" / f"{name}.py")


def generate_timed(model, folder, methods=None):
    """Generate the predictor of ``model`` into ``folder``: (path, wall s)."""
    from cdci_gen import generate

    timing = timed(lambda: generate(model, folder, methods=methods))
    return timing.result, timing.best


def cpu_per_call(calls: int, job, rounds: int = 3) -> float:
    """Best of ``rounds`` rounds of the mean CPU time of ``calls`` calls (s)."""
    return per_call(job, calls, rounds, cpu=process_cpu)


def chain_propagate(folder: Path) -> dict:
    """Propagate per simulated second (CPU time), compiled against the baselines.

    The compiled path propagates over 1 s. The branch-and-bound baseline's
    own integration of a second takes hours (its rates are noisy at the
    integrator's tolerance: 290 evaluations for 1 ms), so it is priced per
    evaluation of its bounds times the evaluations the compiled path needs
    for a second: a lower estimate of its cost. The centered Python path
    propagates over :data:`SHORT_SPANS` ["python"] s, its CPU time divided by
    the span (a rate: the integrator's start weighs more in a short span).
    """
    from cdci_gen import load_predictor

    model = load("trailer_chain")["model"]
    print("1. trailer chain (4 states), propagate per simulated second (CPU time)")
    print(f"   load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    old, t_old = generate_timed(model, folder / "before", BEFORE)
    new, t_new = generate_timed(model, folder / "after")
    print(f"   generation: optimize {t_old:.2f} s, centered {t_new:.2f} s")
    before = load_predictor(old, compile=False)
    after_py = load_predictor(new, compile=False)
    after = load_predictor(new)
    start = wall()
    compiled = after.compiled
    print(f"   compile (centered, C path): {wall() - start:.2f} s")
    if not compiled:
        print("   (no C compiler: no compiled path)")
        return {}
    # best of many short rounds: this machine's speed drifts by ~1.5x over seconds
    t_c = cpu_per_call(20, lambda: after.propagate(0.0, 1.0, *CHAIN_BOX), 60)
    lo, hi = after.propagate(0.0, 1.0, *CHAIN_BOX)
    evaluations = int(after._propagator().failure()[0][2])
    t_bb = cpu_per_call(1, lambda: before.bounds_rhs(*CHAIN_BOX), 2) * evaluations
    span = SHORT_SPANS["python"]
    t_py = cpu_per_call(1, lambda: after_py.propagate(0.0, span, *CHAIN_BOX), 1) / span
    rows = [
        ("centered, compiled (one C call), over 1 s", t_c),
        (f"centered, Python path, over {span:g} s, x{1 / span:g}", t_py),
        (f"branch-and-bound, Python path, {evaluations} evaluations", t_bb),
    ]
    print(f"   compiled: {evaluations} evaluations of the bounds, widths {np.round(hi - lo, 4)}")
    for label, t in rows:
        ratio = "" if t is t_c else f"   compiled {t / t_c:.0f}x faster"
        print(f"   {label:52s} {t * 1e3:13.3f} ms/s{ratio}")
    print(f"   {'target (compiled)':52s} {PROPAGATE_TARGET * 1e3:13.3f} ms/s")
    return dict(rows)


def tightness(folder: Path, n_boxes: int) -> None:
    rng = np.random.default_rng(9)
    print(f"2. face-range looseness per bound, {n_boxes} random boxes")
    chain = load("trailer_chain")["model"]
    paths = {
        "before": generate_timed(chain, folder / "chain-before", BEFORE)[0],
        "after": generate_timed(chain, folder / "chain-after")[0],
    }
    result, violations = looseness(chain, paths, chain_boxes(rng, n_boxes), rng)
    print_looseness("trailer chain (before: branch-and-bound)", result, violations)
    car = load("single_track")
    for key in ("dynamic_model", "model"):
        model = car[key]
        old, t_old = generate_timed(model, folder / f"{key}-before", BEFORE)
        new, t_new = generate_timed(model, folder / f"{key}-after")
        print(f"   single_track {key}: generation before {t_old:.1f} s, after {t_new:.1f} s")
        result, violations = looseness(
            model, {"before": old, "after": new}, car_boxes(rng, n_boxes), rng
        )
        print_looseness(f"single_track {key}", result, violations)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--boxes", type=int, default=100)
    parser.add_argument("--skip-chain", action="store_true")
    parser.add_argument("--skip-looseness", action="store_true")
    options = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        os.environ["CDCI_GEN_CACHE"] = str(folder / "cache")
        if not options.skip_chain:
            chain_propagate(folder)
        if not options.skip_looseness:
            tightness(folder, options.boxes)


if __name__ == "__main__":
    main()
