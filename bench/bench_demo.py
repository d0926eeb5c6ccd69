"""Benchmark of `cdci-gen demo railway` against its 60-s target on a 2-core machine.

Prints, in one run:

- a baseline: the EKF on one 600-s log (filterpy, pure Python), which
  measures how busy the machine is right now;
- the time of one 600-s run of each method (best of 3) and its ratio to
  the baseline, and the time per seed of the Monte Carlo's EKF batches
  (:meth:`~cdci_gen.baselines.ekf.EKFBaseline.run_batch`, 100 seeds at once);
- the CPU seconds of each part of the demo in this process (imports, the
  study's build, the truth's simulation, drawing one seed's readings, one
  run of each method, the figures, and the Monte Carlo's total from the
  per-run figures), with the load average they ran under (the machine is
  shared: wall time on 2 cores is about CPU / 2 only when it is idle);
- the demo's projected wall time for ``--seeds`` and ``--jobs`` from those
  figures, and the measured wall time of the whole demo.

``--profile`` also prints the top functions of one CIO and one EKF run
(cProfile, by own time).

Run: ``.venv/bin/python bench/bench_demo.py [--seeds 200] [--cio-seeds K] [--jobs 2] [--profile]``.
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import io
import os
import pstats
import tempfile
from pathlib import Path

from _common import cpu_with_children, process_cpu, timed

_IMPORT_START = process_cpu()

from cdci_gen.cli.demo import BLAS_THREAD_VARIABLES  # noqa: E402

for _variable in BLAS_THREAD_VARIABLES:  # as the demo does, before numpy loads
    os.environ.setdefault(_variable, "1")

from cdci_gen.cli import main  # noqa: E402
from cdci_gen.studies.railway import figures  # noqa: E402
from cdci_gen.studies.railway.simulate import draw_readings, simulate_truth  # noqa: E402
from cdci_gen.studies.railway.study import (  # noqa: E402
    EKF_BATCH_SEEDS,
    METHODS,
    OUTLIER_CASES,
    Batch,
    RailwayStudy,
    Task,
    monte_carlo,
    run_test1,
    run_test2,
)

IMPORT_CPU = process_cpu() - _IMPORT_START

TARGET_S = 60.0
REPEATS = 3


def ekf_batch_seed(study: RailwayStudy) -> float:
    """Seconds per seed of one Monte Carlo batch of the EKF (best of 3)."""
    batch = Batch("ekf", tuple(range(EKF_BATCH_SEEDS)))
    return timed(lambda: study.batch_misses(batch), REPEATS).best / EKF_BATCH_SEEDS


def best_time(study: RailwayStudy, method: str) -> float:
    """Best wall seconds of one run of ``method`` (of 3)."""
    return timed(lambda: study.estimate(Task(method, 0)), REPEATS).best


def cpu_of(function, repeat: int = 1) -> float:
    """CPU seconds of one call of ``function`` (mean over ``repeat`` calls)."""
    return timed(function, repeat).mean_cpu


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (1 min), {five:.2f} (5 min)"


def cpu_parts(study: RailwayStudy, build: float, seeds: int, cio_seeds: int) -> float:
    """Print the CPU seconds per part of the demo; returns the projected total."""
    print(f"CPU seconds per part, this process ({load()}):")
    truth = study.truth
    per_run = {m: cpu_of(lambda m=m: study.estimate(Task(m, 1)), REPEATS) for m in METHODS}
    parts = {
        "imports": IMPORT_CPU,
        "build (model, predictor, truth)": build,
        "  of which the truth's simulation": cpu_of(simulate_truth),
        "draw one seed's readings": cpu_of(lambda: draw_readings(truth, 3), REPEATS),
        **{f"one run: {m}": seconds for m, seconds in per_run.items()},
    }
    batch = Batch("ekf", tuple(range(EKF_BATCH_SEEDS)))
    ekf_seed = cpu_of(lambda: study.batch_misses(batch)) / EKF_BATCH_SEEDS
    parts[f"one seed of an EKF batch of {EKF_BATCH_SEEDS}"] = ekf_seed
    with tempfile.TemporaryDirectory() as out:
        first = run_test1(study)
        second = run_test2(study, first)
        monte = monte_carlo(study, {"ekf": [0], "cio-aware": [0]})
        jobs = figures.figure_jobs(truth, first, second, monte, Path(out))
        parts["figures (all, serial)"] = cpu_of(lambda: [figures.draw(job) for job in jobs])
    tests = (1 + len(OUTLIER_CASES)) * sum(per_run.values())
    monte_cpu = seeds * ekf_seed + cio_seeds * per_run["cio-aware"]
    parts["Tests 1-2 (from one run each)"] = tests
    parts[f"Monte Carlo ({seeds} EKF, {cio_seeds} CIO runs)"] = monte_cpu
    for part, seconds in parts.items():
        print(f"  {part:<40} {seconds:7.3f} s")
    total = IMPORT_CPU + build + tests + monte_cpu + parts["figures (all, serial)"]
    print(f"  {'projected demo CPU':<40} {total:7.1f} s (wall on 2 idle cores ~ {total / 2:.0f} s)")
    return total


def profile_runs(study: RailwayStudy) -> None:
    for method in ("cio-aware", "ekf"):
        profile = cProfile.Profile()
        profile.enable()
        study.estimate(Task(method, 2))
        profile.disable()
        print(f"cProfile, one {method} run, top 12 by own time:")
        pstats.Stats(profile, stream=_Stdout()).sort_stats("tottime").print_stats(12)


class _Stdout:
    def write(self, text: str) -> int:
        print(text, end="")
        return len(text)


def main_bench() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=200)
    parser.add_argument("--cio-seeds", type=int, default=None, help="(default: --seeds)")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--profile", action="store_true", help="cProfile one run per method")
    args = parser.parse_args()

    building = timed(RailwayStudy)
    study, build = building.result, building.best
    cio_seeds = args.seeds if args.cio_seeds is None else min(args.cio_seeds, args.seeds)
    cpu_parts(study, build, args.seeds, cio_seeds)
    if args.profile:
        profile_runs(study)
    runs = {method: best_time(study, method) for method in METHODS}
    baseline = runs["ekf"]
    print(f"build (model, predictor, truth): {build:.2f} s")
    print(f"baseline: EKF, one 600-s run: {baseline:.3f} s")
    for method, seconds in runs.items():
        print(f"  {method:<11} one run {seconds:.3f} s  ({seconds / baseline:.2f} x EKF)")
    ekf_seed = ekf_batch_seed(study)
    print(
        f"  ekf, Monte Carlo batch of {EKF_BATCH_SEEDS}: {ekf_seed:.4f} s per seed "
        f"({ekf_seed / baseline:.3f} x EKF)"
    )
    tests = (1 + len(OUTLIER_CASES)) * sum(runs.values()) / args.jobs
    monte = (args.seeds * ekf_seed + cio_seeds * runs["cio-aware"]) / args.jobs
    print(
        f"projected demo: build {build:.1f} s + Tests 1-2 {tests:.1f} s + Monte Carlo "
        f"{monte:.1f} s (EKF {args.seeds} seeds, CIO {cio_seeds}, {args.jobs} jobs) + figures"
    )
    print(f"whole demo starts ({load()})")
    with tempfile.TemporaryDirectory() as out:
        command = ["demo", "railway", "--out", out, "--seeds", str(args.seeds),
                   "--cio-seeds", str(cio_seeds), "--jobs", str(args.jobs)]

        def demo():
            with contextlib.redirect_stdout(io.StringIO()), \
                    contextlib.redirect_stderr(io.StringIO()):
                main(command)

        whole = timed(demo, cpu=cpu_with_children)
    cpu, seconds = whole.best_cpu, whole.best
    print(f"whole demo CPU (this process and its workers): {cpu:.1f} s ({load()} at the end)")
    verdict = "meets" if seconds < TARGET_S else "misses"
    print(
        f"measured demo wall time: {seconds:.1f} s ({verdict} the {TARGET_S:.0f}-s target; "
        f"{seconds / baseline:.0f} x the EKF baseline)"
    )


if __name__ == "__main__":
    main_bench()
