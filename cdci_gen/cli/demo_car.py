"""``cdci-gen demo car``: the car study end to end (docs/car-study.md).

For each drive (``--drive``, default all three: urban with two full stops,
country road, highway; ``--duration`` s each, default 600) simulates the
truth with CommonRoad's own ``vehicle_dynamics_st``, writes the log and the
truth, runs the CIO, the EKF and the guaranteed observer on the log,
prints the tables and writes the JSON summary and the figures to ``--out``.
Drives run in parallel on ``--jobs`` processes. Progress goes to stderr,
the tables to stdout.
"""

from __future__ import annotations

import argparse
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path


def _drive(drive: str, duration: float, out: Path) -> tuple[dict, dict, object, float]:
    """One drive in a worker: (scores, estimates, truth, objective); writes its log and truth."""
    from scipy.linalg import LinAlgWarning

    from cdci_gen.studies.car.simulate import write_log, write_truth
    from cdci_gen.studies.car.study import CarStudy, run_drive, score

    study = CarStudy(drive, duration=duration)
    write_log(out / f"car_{drive}_log.csv", study.rows)
    write_truth(out / f"car_{drive}_truth.csv", study.truth)
    with warnings.catch_warnings():
        # where the EKF diverges its covariance turns singular and then NaN (scored as
        # misses, and said in the table)
        warnings.simplefilter("ignore", LinAlgWarning)
        warnings.simplefilter("ignore", RuntimeWarning)
        runs = run_drive(study)
    estimates = {method: run.estimate for method, run in runs.items()}
    return score(study, runs), estimates, study.truth, study.scenario.objectives["psi"]


def run_car(args: argparse.Namespace, progress) -> int:
    """Run the car study; returns the exit status."""
    from cdci_gen.cli.hints import observe_hint
    from cdci_gen.files import output_folder
    from cdci_gen.studies.car import figures
    from cdci_gen.studies.car.report import format_tables
    from cdci_gen.studies.car.simulate import DRIVES
    from cdci_gen.studies.common import write_summary

    out = output_folder(args.out)
    drives = list(DRIVES) if args.drive == "all" else [args.drive]
    duration = args.duration
    progress.say(f"car: {', '.join(drives)}, {duration:g} s each: CommonRoad's truth, then "
                 f"the CIO, the EKF and the guaranteed observer, on {args.jobs} process(es)")
    results = []
    with ProcessPoolExecutor(max_workers=min(args.jobs, len(drives))) as pool:
        futures = [pool.submit(_drive, drive, duration, out) for drive in drives]
        for drive, future in zip(drives, futures, strict=True):
            results.append(future.result())
            progress.say(f"{drive}: done")
    written = []
    for _, estimates, truth, objective in results:
        written += figures.draw_all(truth, estimates, objective, out)
    wall = time.perf_counter() - progress.start
    summary = {"drives": [data for data, _, _, _ in results], "wall_time_s": round(wall, 2)}
    write_summary(out / "car_summary.json", summary)
    print(format_tables(summary["drives"], wall))
    progress.say(f"done in {wall:.1f} s: {out / 'car_summary.json'}, {len(written)} figures")
    progress.say(observe_hint("car", out / f"car_{drives[0]}_log.csv"))
    return 0
