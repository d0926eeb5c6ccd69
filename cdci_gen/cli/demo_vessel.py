"""``cdci-gen demo vessel``: the vessel study end to end.

Simulates Cybership II's manoeuvre (zig-zag about west, then circles; a
30-s GNSS outage), writes the log and the truth, runs the CIO (aware and
paper rules), the EKF and the guaranteed observer on the log, a Monte Carlo
of misses over ``--seeds`` noise seeds (the EKF on all of them, batched; the
CIO on the first ``--cio-seeds``), and the outage with three bound methods
from the same box; prints the tables and writes the JSON summary and the
figures to ``--out``. Progress goes to stderr, the tables to stdout.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

DEFAULT_SEEDS = 100
"""Monte Carlo seeds of the EKF (batched: 0.07 s of CPU a seed)."""

DEFAULT_CIO_SEEDS = 100
"""Monte Carlo seeds of the CIO by default (about 0.8 s of CPU a seed; the whole
demo measured 56 s wall on 2 idle cores, docs/vessel-study.md)."""


def run_vessel(args: argparse.Namespace, progress) -> int:
    """Run the vessel study; returns the exit status."""
    from cdci_gen.cli.hints import observe_hint
    from cdci_gen.files import output_folder
    from cdci_gen.studies.common import METHOD_LABELS, write_summary
    from cdci_gen.studies.vessel import figures
    from cdci_gen.studies.vessel.report import format_tables
    from cdci_gen.studies.vessel.simulate import draw_readings, write_log, write_truth
    from cdci_gen.studies.vessel.study import (
        DEFAULT_SEED,
        Runner,
        VesselStudy,
        monte_carlo,
        outage_growth,
        outage_predictors,
        run_methods,
        summary,
    )

    out = output_folder(args.out)
    seeds = DEFAULT_SEEDS if args.seeds is None else args.seeds
    cio_seeds = min(DEFAULT_CIO_SEEDS if args.cio_seeds is None else args.cio_seeds, seeds)
    progress.say("vessel: loading the model and its predictor, simulating the manoeuvre")
    study = VesselStudy()
    truth = study.truth
    readings = draw_readings(truth, DEFAULT_SEED)
    write_log(out / "vessel_log.csv", truth, readings)
    write_truth(out / "vessel_truth.csv", truth)
    with Runner(study, args.jobs) as runner, tempfile.TemporaryDirectory() as folder:
        names = ", ".join(METHOD_LABELS[m] for m in study.methods)
        progress.say(f"seed {DEFAULT_SEED}: {names}")
        run = run_methods(study, runner, DEFAULT_SEED)
        plan = f"{METHOD_LABELS['cio-aware']} x {cio_seeds} seeds, EKF x {seeds} seeds"
        progress.say(f"Monte Carlo: {plan}, on {args.jobs} process(es)")
        monte = monte_carlo(
            study,
            {"cio-aware": range(cio_seeds), "ekf": range(seeds)},
            runner,
            progress=progress.bar,
        )
        progress.say("GNSS outage: exact, decoupled and plain bounds from the same box")
        growth = outage_growth(study, readings, outage_predictors(study, Path(folder)))
        progress.say(f"figures -> {out}/")
        jobs = figures.figure_jobs(truth, run, readings, growth, out)
        written = runner.map(figures.draw, jobs)
    wall = time.perf_counter() - progress.start
    data = summary(run, monte, truth, growth, wall_time=wall)
    write_summary(out / "vessel_summary.json", data)
    print(format_tables(data))
    progress.say(f"done in {wall:.1f} s: {out / 'vessel_summary.json'}, {len(written)} figures")
    progress.say(observe_hint("vessel", out / "vessel_log.csv"))
    return 0
