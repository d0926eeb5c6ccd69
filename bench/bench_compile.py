"""Benchmark: building the compiled path of large models (issue 9, "Compilation that scales").

Prints, for synthetic generated modules (bench/synthetic_module.py: natural
interval extensions of rates of ~4 operations per term, 350 terms ~ 1500
operations per rate, the size of a multi-body car model's):

1. the build of the C library in a fresh cache, today's recipe (bounds
   recorded as a tape above 30 000 instructions, the sources compiled at once,
   then linked) against the recipe before it (CasADi SX Function, its
   generated straight-line C and the driver in one ``cc -O2`` call), measured
   in the same run on the same model: wall time, the Python side's CPU time
   and the compilers' CPU time (wall times on a loaded machine overstate);
2. the cost of one ``propagate`` over 10 ms on each library (a tape is
   interpreted: slower per instruction than straight-line code);
3. the large model (``--states``, default 29) with today's recipe only
   (the old recipe on it is hours; ``--baseline-large`` runs it anyway);
4. the built-in single-track car (61 000 instructions: above
   ``UNITS_THRESHOLD``), built three ways in the same run, each in a fresh
   cache: the whole bounds as an interpreted tape (the recipe before units),
   in units at -O1 (today) and in units at -O2; per way the build's CPU
   (Python, compilers) and wall time, the cost of one bounds evaluation and
   ``propagate`` per simulated second from the representative box and from
   standstill (the driver's accepted / rejected steps and evaluations), and
   whether its results are the tape's bit for bit; and, for the evaluation
   count, units integrating with Dormand-Prince 5(4) instead of the model's
   8(5,3) (not used: the largest relative difference to the tape's result
   is printed).

Targets: a 29-state model builds in under 60 s; every built-in model's C
build under 60 s of CPU.

Run: ``python bench/bench_compile.py [--states 29] [--terms 350] [--medium 2]
[--parts synthetic,single_track]``
"""

from __future__ import annotations

import argparse
import os
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from cdci_gen.builtin import predictor_file
from cdci_gen.runtime import compiled as cpath
from cdci_gen.runtime import integrate as rk
from cdci_gen.runtime import units
from cdci_gen.runtime.predictor import load_predictor

from _common import children_cpu, thread_cpu, timed
from model_boxes import CASES
from synthetic_module import write_module

TARGET = 60.0


def build_today(path: Path) -> object:
    """Today's build (load_predictor in a fresh cache): the propagator."""
    pred = load_predictor(path, compile=True)
    assert pred.compiled
    return pred._propagator()


def build_before(path: Path) -> object:
    """The recipe before: SX Function, generated C, one ``cc -O2`` of both sources."""
    pred = load_predictor(path, compile=False)
    module = pred._module
    cc = cpath.compiler()
    work = Path(tempfile.mkdtemp(dir=cpath.cache_dir()))
    cpath.write_sources(module, cpath.StraightLine(cpath.bounds_function(module)), work)
    command = [cc[0], "-O2", "-shared", "-fPIC", "-ffp-contract=off", "-o", "lib.so",
               "cdci_bounds_gen.c", "cdci_driver.c", "-lm"]
    subprocess.run(command, cwd=work, check=True)
    import ctypes

    n = len(module.STATES)
    domain = np.array(module.STATE_DOMAIN, dtype=np.float64).reshape(n, 2)
    return cpath.CompiledPropagator(
        ctypes.CDLL(str(work / "lib.so")), n, len(module.INPUTS), len(module.PARAMETERS),
        (domain[:, 0], domain[:, 1]),
    )


def timed_build(job, path: Path) -> tuple[object, float, float, float]:
    """A build in a fresh cache: (propagator, wall s, CPU s of this process, of the compilers)."""
    os.environ["CDCI_GEN_CACHE"] = tempfile.mkdtemp(prefix="bench-compile-")
    compilers = children_cpu()
    timing = timed(lambda: job(path))
    return timing.result, timing.best, timing.best_cpu, children_cpu() - compilers


def propagate_cost(propagator, n: int, repeat: int = 3) -> float:
    """Best time (s) of one C propagate over 10 ms of a small box."""
    lo = np.linspace(-1.0, 0.0, n)
    box = [lo, lo + 0.01, np.array([0.0, 0.1]), np.array([0.1, 0.2]),
           np.full(8, 0.9), np.full(8, 1.1)]
    timing = timed(lambda: propagator.run(0.0, 0.01, box, 0, 1e-11, 1e-13, 100_000), repeat)
    code, _ = timing.result
    assert code == cpath.CODE_OK, code
    return timing.best


def row(label: str, figures: tuple) -> None:
    _, wall, cpu, cc = figures
    print(f"   {label:34s} {wall:9.1f} {cpu:9.1f} {cc:9.1f}")


#: The recipes of part 4: name -> (UNITS_THRESHOLD, TAPE_THRESHOLD, unit flags, tableau;
#: None: the model's, Dormand-Prince 8(5,3)).
RECIPES = {
    "tape (before)": (0, 0, cpath._UNIT_CFLAGS, None),
    "units -O1 (today)": (cpath.UNITS_THRESHOLD, cpath.TAPE_THRESHOLD, cpath._UNIT_CFLAGS, None),
    "units -O2": (cpath.UNITS_THRESHOLD, cpath.TAPE_THRESHOLD, ("-O2", *cpath._CFLAGS[1:]), None),
    "units, DP 5(4)": (
        cpath.UNITS_THRESHOLD, cpath.TAPE_THRESHOLD, cpath._UNIT_CFLAGS, rk.DORMAND_PRINCE_54
    ),
}


ROUNDS = 3  # rounds of propagates, the libraries in turn (a loaded machine is noisy)


def _propagate_second(propagator, box) -> tuple[float, np.ndarray, np.ndarray]:
    """CPU (s) of a compiled propagate over 1 s, its result and the driver's info."""
    timing = timed(lambda: propagator.run(0.0, 1.0, box, 0, 1e-11, 1e-13, 1_000_000),
                   cpu=thread_cpu)
    code, y = timing.result
    assert code == cpath.CODE_OK, code
    return timing.best_cpu, y, propagator.failure()[0]


def single_track() -> None:
    """Part 4: the single-track car as a tape, in units at -O1 and at -O2."""
    import casadi as ca

    from cdci_gen.runtime.tape import record_bounds

    path = predictor_file("single_track")
    case = CASES["single_track"]
    module = load_predictor(path, compile=False)._module
    code, constants, slots = record_bounds(module)
    codes = {name: getattr(ca, name) for name in cpath.TAPE_OPS}
    split = units.split(code, constants, slots, cpath.TAPE_OPS, codes, cpath.UNITS_PRELUDE)
    print(f"4. single_track: {code.shape[0]} instructions; in units: {len(split.sizes)} units of "
          f"<= {max(split.sizes)} instructions in {len(split.files)} files, the same "
          f"{sum(split.sizes)} instructions (none recomputed), {split.crossing} values passed "
          "between units")
    print(f"   load {os.getloadavg()[0]:.2f}; propagate: best of {ROUNDS} rounds, the libraries "
          "in turn")
    saved = cpath.UNITS_THRESHOLD, cpath.TAPE_THRESHOLD, cpath._UNIT_CFLAGS, rk.tableau_for
    built = {}
    try:
        for label, (*recipe, tableau) in RECIPES.items():
            cpath.UNITS_THRESHOLD, cpath.TAPE_THRESHOLD, cpath._UNIT_CFLAGS = recipe
            rk.tableau_for = saved[3] if tableau is None else (lambda _, t=tableau: t)
            built[label] = timed_build(build_today, path)
    finally:
        cpath.UNITS_THRESHOLD, cpath.TAPE_THRESHOLD, cpath._UNIT_CFLAGS, rk.tableau_for = saved
    boxes = (case.box, case.standstill)
    best = {(label, b): np.inf for label in built for b in range(2)}
    runs = {}
    for _ in range(ROUNDS):
        for label, (propagator, *_) in built.items():
            for b, box in enumerate(boxes):
                cpu, y, info = _propagate_second(propagator, box)
                best[label, b] = min(best[label, b], cpu)
                runs[label, b] = (y, info)
    print(f"   {'recipe':20s} {'wall s':>7s} {'py cpu':>7s} {'cc cpu':>7s} | from the box: "
          f"{'ms/s':>7s} {'us/ev':>6s} acc/rej/evals | from rest: {'ms/s':>7s} acc/rej/evals "
          "| = tape")
    first = next(iter(built))
    for label, (_, wall, cpu, cc) in built.items():
        cells = []
        for b in range(2):
            acc, rej, evals = (int(v) for v in runs[label, b][1][:3])
            seconds = best[label, b]
            cells.append((seconds * 1e3, seconds / evals * 1e6, f"{acc}/{rej}/{evals}"))
        gap = max(
            float(np.max(np.abs(runs[label, b][0] - runs[first, b][0])
                         / np.maximum(np.abs(runs[first, b][0]), 1e-300)))
            for b in range(2)
        )
        same = "yes" if gap == 0.0 else f"{gap:.1g} rel"
        (box_ms, box_us, box_counts), (rest_ms, _, rest_counts) = cells
        print(f"   {label:20s} {wall:7.1f} {cpu:7.1f} {cc:7.1f} | {'':13s} {box_ms:7.0f} "
              f"{box_us:6.0f} {box_counts:13s} | {'':10s} {rest_ms:7.0f} {rest_counts:13s} "
              f"| {same}")
    tape, today = best[first, 0], best["units -O1 (today)", 0]
    print(f"   propagate from the box, tape / units today: {tape / today:.1f}x; "
          f"load {os.getloadavg()[0]:.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=29)
    parser.add_argument("--terms", type=int, default=350)
    parser.add_argument("--medium", type=int, default=2, help="states of the before/after model")
    parser.add_argument("--baseline-large", action="store_true")
    parser.add_argument("--parts", default="synthetic,single_track",
                        help="synthetic (parts 1-3), single_track (part 4)")
    args = parser.parse_args()
    parts = args.parts.split(",")
    if "synthetic" in parts:
        synthetic(args)
    if "single_track" in parts:
        single_track()


def synthetic(args) -> None:
    """Parts 1-3: the synthetic models."""
    folder = Path(tempfile.mkdtemp(prefix="bench-compile-models-"))
    medium = write_module(folder / "medium.py", args.medium, args.terms)
    large = write_module(folder / "large.py", args.states, args.terms)
    header = f"   {'build':34s} {'wall s':>9s} {'py cpu s':>9s} {'cc cpu s':>9s}"

    print(f"1. before/after on a {args.medium}-state model ({args.terms} terms per rate)")
    print(header)
    today = timed_build(build_today, medium)
    before = timed_build(build_before, medium)
    row("today (units above 30 000 instr.)", today)
    row("before (straight-line C, -O2)", before)
    print(f"   wall ratio before/today: {before[1] / today[1]:.1f}x")

    print("2. one propagate over 10 ms on each library (ms)")
    t_today = propagate_cost(today[0], args.medium)
    t_before = propagate_cost(before[0], args.medium)
    print(f"   today {t_today * 1e3:.3f}   before {t_before * 1e3:.3f}   "
          f"ratio {t_today / t_before:.2f}x")

    print(f"3. the large model: {args.states} states, {args.terms} terms per rate")
    print(header)
    big = timed_build(build_today, large)
    row("today", big)
    verdict = "met" if big[1] < TARGET else "NOT met (see py/cc cpu: machine load)"
    print(f"   target under {TARGET:.0f} s wall: {verdict}")
    print(f"   one propagate over 10 ms: {propagate_cost(big[0], args.states) * 1e3:.1f} ms")
    if args.baseline_large:
        row("before", timed_build(build_before, large))


if __name__ == "__main__":
    main()
