"""Benchmark of `cdci-gen demo railway` against its 60-s target on a 2-core machine.

Prints, in one run:

- a baseline: the EKF on one 600-s log (filterpy, pure Python), which
  measures how busy the machine is right now;
- the time of one 600-s run of each method (best of 3) and its ratio to
  the baseline;
- the demo's projected wall time for ``--seeds`` and ``--jobs`` from those
  figures, and the measured wall time of the whole demo.

Run: ``.venv/bin/python bench/bench_demo.py [--seeds 200] [--cio-seeds K] [--jobs 2]``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import tempfile
import time

from cdci_gen.cli.demo import BLAS_THREAD_VARIABLES

for _variable in BLAS_THREAD_VARIABLES:  # as the demo does, before numpy loads
    os.environ.setdefault(_variable, "1")

from cdci_gen.cli import main  # noqa: E402
from cdci_gen.studies.railway.study import (  # noqa: E402
    METHODS,
    OUTLIER_CASES,
    RailwayStudy,
    Task,
)

TARGET_S = 60.0
REPEATS = 3


def best_time(study: RailwayStudy, method: str) -> float:
    best = float("inf")
    for _ in range(REPEATS):
        start = time.perf_counter()
        study.estimate(Task(method, 0))
        best = min(best, time.perf_counter() - start)
    return best


def main_bench() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=200)
    parser.add_argument("--cio-seeds", type=int, default=None, help="(default: --seeds)")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()

    start = time.perf_counter()
    study = RailwayStudy()
    build = time.perf_counter() - start
    runs = {method: best_time(study, method) for method in METHODS}
    baseline = runs["ekf"]
    print(f"build (model, predictor, truth): {build:.2f} s")
    print(f"baseline: EKF, one 600-s run: {baseline:.3f} s")
    for method, seconds in runs.items():
        print(f"  {method:<11} one run {seconds:.3f} s  ({seconds / baseline:.1f} x EKF)")
    tests = (1 + len(OUTLIER_CASES)) * sum(runs.values()) / args.jobs
    cio_seeds = args.seeds if args.cio_seeds is None else min(args.cio_seeds, args.seeds)
    monte = (args.seeds * runs["ekf"] + cio_seeds * runs["cio-aware"]) / args.jobs
    print(
        f"projected demo: build {build:.1f} s + Tests 1-2 {tests:.1f} s + Monte Carlo "
        f"{monte:.1f} s (EKF {args.seeds} seeds, CIO {cio_seeds}, {args.jobs} jobs) + figures"
    )
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            main(
                [
                    "demo",
                    "railway",
                    "--out",
                    out,
                    "--seeds",
                    str(args.seeds),
                    "--cio-seeds",
                    str(cio_seeds),
                    "--jobs",
                    str(args.jobs),
                ]
            )
        wall = time.perf_counter() - start
    verdict = "meets" if wall < TARGET_S else "misses"
    print(
        f"measured demo wall time: {wall:.1f} s ({verdict} the {TARGET_S:.0f}-s target; "
        f"{wall / baseline:.0f} x the EKF baseline)"
    )


if __name__ == "__main__":
    main_bench()
