"""Benchmark: the 600-s railway log through the observer's batch API vs filterpy's EKF.

The study's log (601 instants, 5 sensors, an Fj row every second) is run
through :meth:`cdci_gen.observer.Observer.run` and through the study's EKF
baseline (filterpy's ``ExtendedKalmanFilter``) on the same readings, in the
same process. Prints the time per run of each (best and median of several),
the ratio, the target (under 0.3 s per observer run), and where the
observer's time goes (the predictor's ``propagate`` and ``derived`` calls,
through its box runner, versus the observer's own bookkeeping and search).

``--validated``: instead, the observer run with the validated mode
(``scenario.with_validated()``, what ``cdci-gen observe --validated`` runs)
against the default run, side by side: the time of each (best of N, wall
and CPU), their ratio (issue 21's target: at most 3) and the predictor's
share of each.

``--baseline CHECKOUT``: instead, the same run against another checkout's
package (issue 22: no slower than the pre-engine observer, commit 28cc5ff,
in a second worktree): this package draws the log once; for each of
``--pairs`` pairs, a child process of each package (``PYTHONPATH`` the
checkout, this interpreter) builds its observer from its own model file,
generated predictor and compiled path on that log's readings and track,
and times ``--repeat`` runs after a warm-up (thread CPU); it prints both
and their ratio per pair. With ``--instructions`` each child runs under
``valgrind --tool=callgrind`` twice, 0 and 2 runs after the warm-up, and a
run's instructions are half the difference (the machine's load does not
change them).

Measured (issue 22, session 5; the log of seed 0, its 1200 propagates;
callgrind by the same procedure in scripts, the baseline 28cc5ff in a
second worktree, load 12; docs/architecture.md): 524.2 M instructions
a run at 28cc5ff, 535.6 M at dd45869 (session 4's end), 506.0 M with the
breakpoint landing before the error control and the inline roundings
(this session; 0.965 of 28cc5ff): the compiled path 79.5 M at 28cc5ff, 90.7 M at
dd45869, 61.5 M now (railway.so 55.9 / 60.2 / 40.7 M, libffi's region, the
integrator's loop, 19.2 / 23.7 / 17.6 M, libm 4.5 / 6.8 / 3.2 M), Python
354.1 / 352.3 / 353.1 M; 60 144, 63 030 and 42 150 evaluations of the
bounds. That landing was taken back (b182e57, unsound on a convex table:
docs/architecture.md); by this bench's ``--instructions``, load ~2,
536.4 M a run against 522.8 M at 28cc5ff (1.026) after, 505.7 M against
525.2 M (0.963) before.

Run: ``.venv/bin/python bench/bench_observer.py [--repeat N] [--validated]
[--baseline CHECKOUT [--pairs N] [--instructions]]``
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import norm

from _common import Stopwatch, railway_log, timed

TARGET_SECONDS = 0.3
ROOT = Path(__file__).resolve().parent.parent


def stopwatch_on(predictor, names) -> Stopwatch:
    """A stopwatch on the predictor calls of every box runner the predictor makes
    from now on: the observer calls the predictor through
    ``predictor.box_runner(...)`` (its ``propagate`` and ``derived``)."""
    stopwatch = Stopwatch()
    make_runner = predictor.box_runner

    def box_runner(*args, **kwargs):
        runner = make_runner(*args, **kwargs)
        for name in names:
            setattr(runner, name, stopwatch.wrap(name, getattr(runner, name)))
        return runner

    predictor.box_runner = box_runner
    return stopwatch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="runs of each (default 5)")
    parser.add_argument("--validated", action="store_true",
                        help="the validated mode's run against the default's")
    parser.add_argument("--baseline", type=Path,
                        help="a checkout whose observer runs the same log beside this one")
    parser.add_argument("--pairs", type=int, default=6, help="child pairs with --baseline")
    parser.add_argument("--instructions", action="store_true",
                        help="with --baseline: callgrind's instruction counts instead of CPU")
    parser.add_argument("--child", nargs=2, metavar=("CHECKOUT", "LOG"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(Path(args.child[0]), Path(args.child[1]), args.repeat)
        return
    if args.validated:
        compare_validated(args.repeat)
        return
    if args.baseline:
        compare_baseline(args.baseline.resolve(), args.pairs, args.repeat, args.instructions)
        return

    from cdci_gen.baselines.ekf import PAPER_SIGMA, EKFBaseline, compile_model
    from cdci_gen.studies.railway.simulate import SENSOR_QUANTITY, TABLE_1

    log = railway_log()
    scenario, predictor, rows, readings = log.scenario, log.predictor, log.rows, log.readings
    breakpoints, rates = log.truth.track.table()

    def observe():
        return log.observer().run(readings)

    initial = [scenario.initial[state] for state in predictor.states]
    z = np.array([float(norm.isf(prior.risk / 2)) for prior in initial])
    half = np.array([(prior.upper - prior.lower) / 2 for prior in initial])
    ekf = EKFBaseline(
        compile_model(log.namespace["model"]),
        sensors=SENSOR_QUANTITY,
        sigma=PAPER_SIGMA,
        parameters=TABLE_1,
        tables={"r": (breakpoints, rates)},
        x0=[(prior.lower + prior.upper) / 2 for prior in initial],
        P0=np.diag((half / z) ** 2),
    )

    result = observe()  # warm-up: compiled path, caches
    ekf.run(rows)
    instants = len(result.times)
    sensors = len({r.channel for r in readings} - set(predictor.inputs))
    cio = timed(observe, args.repeat)
    kalman = timed(lambda: ekf.run(rows), args.repeat)
    stopwatch = stopwatch_on(predictor, ("propagate", "derived"))
    split = []
    for _ in range(args.repeat):
        stopwatch.reset()
        run_time = timed(observe).best
        split.append((run_time, dict(stopwatch.total), dict(stopwatch.calls)))
    profiled, totals, calls_of = min(split, key=lambda item: item[0])

    print(f"railway log: {instants} instants, {sensors} sensors, {len(readings)} rows;"
          f" compiled predictor: {predictor.compiled}")
    print(f"{'method':<28}{'best (s)':>10}{'median (s)':>12}")
    print(f"{'CIO, batch API (aware)':<28}{cio.best:>10.3f}{cio.median:>12.3f}")
    print(f"{'EKF (filterpy)':<28}{kalman.best:>10.3f}{kalman.median:>12.3f}")
    print(f"ratio CIO / EKF (best): {cio.best / kalman.best:.2f}")
    verdict = "met" if cio.best < TARGET_SECONDS else "NOT met"
    print(f"target: CIO under {TARGET_SECONDS} s per run: {verdict}")
    own = profiled - sum(totals.values())
    print(f"where the CIO's time goes (fastest of {args.repeat} timed runs, {profiled:.3f} s):")
    for name in ("propagate", "derived"):
        calls = calls_of.get(name, 0)
        total = totals.get(name, 0.0)
        print(f"  predictor.{name:<10} {calls:5d} calls {total:7.3f} s"
              f" ({1e3 * total / max(calls, 1):.3f} ms per call)")
    print(f"  observer (search, bookkeeping) {own:7.3f} s"
          f" ({1e3 * own / max(instants, 1):.3f} ms per instant)")


def child(checkout: Path, log_file: Path, repeat: int) -> None:
    """In a child process whose ``cdci_gen`` is ``checkout``'s: its observer on the
    pickled log (readings and track), a warm-up and ``repeat`` timed runs; prints
    one JSON line (the thread CPU of each run, s)."""
    import time

    import cdci_gen
    from cdci_gen import load_predictor
    from cdci_gen.model import load_model_file
    from cdci_gen.observer import Observer, Reading
    from cdci_gen.runtime.tables import Table

    if not Path(cdci_gen.__file__).resolve().is_relative_to(checkout):
        raise SystemExit(f"cdci_gen imported from {cdci_gen.__file__}, not {checkout}")
    with open(log_file, "rb") as f:
        rows, (x, r) = pickle.load(f)
    scenario = load_model_file(str(checkout / "models" / "railway.py"))["scenario"]
    predictor = load_predictor(checkout / "generated" / "railway.py")
    tables = {"r": Table(x, r, name="r")}
    readings = [Reading(*row) for row in rows]
    Observer(predictor, scenario, tables=tables).run(readings)  # warm-up: compile, caches
    cpu = []
    for _ in range(repeat):
        start = time.thread_time()
        Observer(predictor, scenario, tables=tables).run(readings)
        cpu.append(time.thread_time() - start)
    print(json.dumps({"cpu": cpu}))


def run_child(checkout: Path, log_file: Path, repeat: int, callgrind: bool = False) -> Any:
    """:func:`child` in a process of this interpreter with ``checkout`` first on
    ``PYTHONPATH``: its JSON, or with ``callgrind`` the instructions valgrind
    counted in the whole process."""
    command = [sys.executable, str(Path(__file__).resolve()), "--child", str(checkout),
               str(log_file), "--repeat", str(repeat)]
    if callgrind:
        command = ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", *command]
    env = {**os.environ, "PYTHONPATH": str(checkout), "OPENBLAS_NUM_THREADS": "1"}
    done = subprocess.run(command, env=env, cwd=checkout, capture_output=True, text=True,
                          check=True)
    if callgrind:
        return int(re.search(r"Collected : (\d+)", done.stderr).group(1))
    return json.loads(done.stdout.strip().splitlines()[-1])


def compare_baseline(baseline: Path, pairs: int, repeat: int, instructions: bool) -> None:
    """The 600-s railway run of this package and of ``baseline``'s, in child pairs."""
    log = railway_log()
    with tempfile.TemporaryDirectory(prefix="bench-observer-") as tmp:
        log_file = Path(tmp) / "log.pkl"
        with open(log_file, "wb") as f:
            pickle.dump(([tuple(r) for r in log.readings], log.truth.track.table()), f)
        sides = {"baseline": baseline, "this": ROOT}
        if instructions:
            per_run = {}
            for name, checkout in sides.items():
                counts = [run_child(checkout, log_file, r, callgrind=True) for r in (0, 2)]
                per_run[name] = (counts[1] - counts[0]) / 2
                print(f"{name:<9} {checkout}: {per_run[name] / 1e6:.1f} M instructions a run")
            ratio = per_run["this"] / per_run["baseline"]
            verdict = "met" if ratio <= 1.0 else "NOT met"
            print(f"this / baseline: {ratio:.3f}; target at most 1: {verdict}")
            return
        ratios = []
        print(f"{'pair':<6}{'baseline CPU (s)':>18}{'this CPU (s)':>14}{'ratio':>8}"
              f"   (median of {repeat} runs each)")
        for k in range(pairs):
            cpu = {name: statistics.median(run_child(path, log_file, repeat)["cpu"])
                   for name, path in sides.items()}
            ratios.append(cpu["this"] / cpu["baseline"])
            print(f"{k:<6}{cpu['baseline']:>18.4f}{cpu['this']:>14.4f}{ratios[-1]:>8.3f}")
        ratio = statistics.median(ratios)
        verdict = "met" if ratio <= 1.0 else "NOT met"
        print(f"this / baseline, median of {pairs} pairs: {ratio:.3f} (spread "
              f"{min(ratios):.3f}-{max(ratios):.3f}); target at most 1: {verdict}")


def compare_validated(repeat: int) -> None:
    """The railway log's observer run, default and validated, side by side."""
    import time

    log = railway_log()
    modes = {"default": log.scenario, "validated": log.scenario.with_validated()}
    best = {}
    for name, scenario in modes.items():
        log.observer(scenario).run(log.readings)  # warm-up: libraries, tapes
        stopwatch = stopwatch_on(log.predictor, ("propagate",))
        wall, cpu, share = [], [], []
        for _ in range(repeat):
            stopwatch.reset()
            start, start_cpu = time.perf_counter(), time.process_time()
            log.observer(scenario).run(log.readings)
            wall.append(time.perf_counter() - start)
            cpu.append(time.process_time() - start_cpu)
            share.append(stopwatch.total.get("propagate", 0.0) / wall[-1])
        log.predictor.box_runner = type(log.predictor).box_runner.__get__(log.predictor)
        best[name] = (min(wall), min(cpu), float(np.median(share)))
    print(f"{'railway observer run':<24}{'wall best (s)':>14}{'CPU best (s)':>14}"
          f"{'propagate share':>17}")
    for name, (wall, cpu, share) in best.items():
        print(f"{name:<24}{wall:>14.3f}{cpu:>14.3f}{share:>16.0%}")
    ratio_wall = best["validated"][0] / best["default"][0]
    ratio_cpu = best["validated"][1] / best["default"][1]
    verdict = "met" if ratio_cpu <= 3.0 else "NOT met"
    print(f"validated / default: {ratio_wall:.2f} (wall), {ratio_cpu:.2f} (CPU); "
          f"target at most 3: {verdict}")


if __name__ == "__main__":
    main()
