"""``cdci-gen demo railway|vessel|car``: a study end to end (the vessel's in
:mod:`.demo_vessel`, the car's in :mod:`.demo_car`).

Simulates the embedded scenario, runs the confidence interval observer
(selection-aware and paper rules), the EKF and the guaranteed observer on the
same log (Test 1), on three logs with an outlier at t = 25 s (Test 2) and on
``--seeds`` noise seeds in parallel (Monte Carlo), then prints the summary
table and writes the JSON summary, the figures and the simulated log files
to ``--out``. Progress goes to stderr, the table to stdout.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

HELP = "run a study end to end (railway, vessel, car): summary table, JSON, figures"

EXAMPLES = (
    ("cdci-gen demo railway",
     "the paper's railway study: tables on stdout; figures, JSON, log and track in out/"),
    ("cdci-gen demo vessel --seeds 10 --out vessel",
     "the vessel study with a 10-seed Monte Carlo, into vessel/"),
    ("cdci-gen demo car --drive urban --duration 60",
     "the car study on the first minute of its urban drive (CommonRoad's truth)"),
)

STUDIES = ("railway", "vessel", "car")

CAR_DRIVES = ("all", "urban", "country", "highway")
"""``--drive`` choices of the car study."""

HORIZON_SEEDS = 20
"""Monte Carlo seeds of the railway's CIO with horizon fusion, at most (a run costs
about eight CIO runs: docs/observer.md, "Horizon fusion")."""

DEFAULT_SEEDS = 200
"""Monte Carlo seeds of the railway's Test 1 (the CIO's can be fewer: ``--cio-seeds``)."""


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be at least 1")
    return value


def _positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    ticks = round(value * 100)
    if not value > 0 or abs(ticks - value * 100) > 1e-6 or ticks < 1:
        raise argparse.ArgumentTypeError(f"{text} is not a positive whole number of 0.01 s")
    return ticks / 100


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the demo's arguments."""
    parser.add_argument("study", choices=STUDIES, help="the study to run")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("out"),
        metavar="DIR",
        help="folder for figures, JSON and logs (default: out)",
    )
    parser.add_argument(
        "--seeds",
        type=_positive,
        metavar="N",
        help=f"Monte Carlo seeds (default: railway {DEFAULT_SEEDS}, vessel 100)",
    )
    parser.add_argument(
        "--cio-seeds",
        type=_positive,
        metavar="K",
        help="Monte Carlo seeds for the CIO, the first K of --seeds (default: all)",
    )
    parser.add_argument(
        "--drive", choices=CAR_DRIVES, default="all",
        help="car only: the drive to run (default: all, urban with two full stops, country "
        "road and highway)",
    )
    parser.add_argument(
        "--duration", type=_positive_seconds, default=600.0, metavar="S",
        help="car only: length of each drive in seconds, a whole number of 0.01-s ticks "
        "(default: 600)",
    )
    parser.add_argument(
        "--jobs",
        type=_positive,
        metavar="J",
        default=os.cpu_count() or 1,
        help=f"worker processes for the runs and figures (default: the cores, "
        f"{os.cpu_count() or 1} here)",
    )


class _Progress:
    """Progress lines on stderr; a bar redrawn in place when stderr is a terminal."""

    def __init__(self, stream=None) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.tty = self.stream.isatty()
        self.start = time.perf_counter()
        self._last_decile = -1

    def say(self, message: str) -> None:
        elapsed = time.perf_counter() - self.start
        print(f"[{elapsed:5.1f} s] {message}", file=self.stream, flush=True)

    def bar(self, done: int, total: int) -> None:
        width = 30
        filled = round(width * done / total)
        line = f"  Monte Carlo [{'#' * filled}{'.' * (width - filled)}] {done}/{total} runs"
        if self.tty:
            end = "\n" if done == total else ""
            print("\r" + line, end=end, file=self.stream, flush=True)
            return
        decile = 10 * done // total
        if decile != self._last_decile:
            self._last_decile = decile
            print(line, file=self.stream, flush=True)


BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
"""Set to 1 (unless the user set them) before numpy loads: see :func:`run`."""


def run(args: argparse.Namespace) -> int:
    """Run the study; returns the exit status.

    The study's matrices are 3 x 3 to 5 x 5 and its parallelism is one
    process per core, so BLAS threads only add contention (they doubled the
    EKF's time on this 2-core machine): they are limited to one per process
    when numpy is not loaded yet.
    """
    for variable in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(variable, "1")
    if args.study == "vessel":
        from cdci_gen.cli.demo_vessel import run_vessel

        return run_vessel(args, _Progress())
    if args.study == "car":
        from cdci_gen.cli.demo_car import run_car

        return run_car(args, _Progress())
    if args.seeds is None:
        args.seeds = DEFAULT_SEEDS
    from cdci_gen.cli.hints import observe_hint
    from cdci_gen.files import output_folder
    from cdci_gen.studies.railway import figures
    from cdci_gen.studies.railway.report import format_tables
    from cdci_gen.studies.railway.simulate import draw_readings, write_log, write_truth
    from cdci_gen.studies.railway.study import (
        DEFAULT_SEED,
        METHOD_LABELS,
        OUTLIER_CASES,
        RailwayStudy,
        Runner,
        monte_carlo,
        run_test1,
        run_test2,
        summary,
        write_summary,
    )

    progress = _Progress()
    out = output_folder(args.out)
    progress.say("railway: loading the model and its predictor, simulating 600 s of truth")
    study = RailwayStudy()
    truth = study.truth
    write_log(out / "railway_log.csv", truth, draw_readings(truth, DEFAULT_SEED))
    write_truth(out / "railway_truth.csv", truth)
    truth.track.write_csv(out / "railway_track.csv")
    with Runner(study, args.jobs) as runner:
        names = ", ".join(METHOD_LABELS[m] for m in study.methods)
        progress.say(f"Test 1: uniform noise, seed {DEFAULT_SEED}: {names}")
        first = run_test1(study, runner, DEFAULT_SEED)
        channels = ", ".join(OUTLIER_CASES.values())
        progress.say(f"Test 2: an outlier at t = 25 s on {channels}, one run each")
        second = run_test2(study, first, runner, DEFAULT_SEED)
        cio_seeds = args.seeds if args.cio_seeds is None else min(args.cio_seeds, args.seeds)
        seeds = {
            "cio-aware": range(cio_seeds),
            "cio-horizon": range(min(cio_seeds, HORIZON_SEEDS)),
            "ekf": range(args.seeds),
        }
        plan = ", ".join(f"{METHOD_LABELS[m]} x {len(s)} seeds" for m, s in seeds.items())
        progress.say(f"Monte Carlo of Test 1: {plan}, on {args.jobs} process(es)")
        monte = monte_carlo(study, seeds, runner, progress=progress.bar)
        progress.say(f"figures -> {out}/")
        written = runner.map(figures.draw, figures.figure_jobs(truth, first, second, monte, out))
    wall = time.perf_counter() - progress.start
    data = summary(first, second, monte, truth, wall_time=wall)
    write_summary(out / "railway_summary.json", data)
    print(format_tables(data))
    progress.say(f"done in {wall:.1f} s: {out / 'railway_summary.json'}, {len(written)} figures")
    progress.say(observe_hint("railway", out / "railway_log.csv",
                              {"r": out / "railway_track.csv"}))
    return 0
