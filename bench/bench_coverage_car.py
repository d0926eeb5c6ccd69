"""Benchmark: where a car coverage campaign's time goes, against its target, in one run.

The target (issue 20): ``cdci-gen coverage car`` (its default scenario, finite
memory included; risk 1e-2 per reading, aware rule), 1000 runs of 60 s in
under 15 minutes on 2 cores, i.e. at most 30 ms of CPU per simulated
second of a run. On one chunk of ``--runs`` runs of ``--duration`` s, all in
this process, one after the other on the same drawn data:

- **simulate**: the chunk's truths integrated together and its logs drawn
  (:meth:`SimulatedSetup.sample`, docs/simulation.md);
- **observe, lockstep**: the chunk through the lockstep observer, one
  lockstep per group of runs with the same rows (the course is silent
  below 2 m/s), with the CPU time in the predictor's batched ``propagate``
  (of the lockstep itself), and the runs that leave the lockstep rerun
  alone by the one-run observer (none since the heading's initial (-pi, pi)
  starts two periods wide, docs/observer.md "Angles": before, 7 % left at
  the first course reading);
- **campaign chunk**: :func:`~cdci_gen.coverage.campaign.run_chunk` on the
  same runs, simulation included, as a campaign runs them: a group of one
  run by the one-run observer, the runs that leave a lockstep at one
  instant in a lockstep of their own;
- baseline, **observe, one run at a time**: ``--loop-runs`` of the same runs
  through the one-run observer (the shape before the lockstep);
- **observe, lockstep, horizons off**: the same chunk with the scenario's
  finite memory turned off. At risk 1e-2 no window of the car's can meet its
  objective (3 s hold about 840 readings, P(more than 2 fail) is 0.99
  against the objective's 0.032), so the estimates and risks are the
  same as with it, which the bench checks instant by instant: the floor of
  what skipping windows that can never be chosen buys (the observer drops
  a window once its risk passes the objective and computes a window's
  boxes only once it may be chosen, docs/correction.md §6c, so at 1e-2 it
  propagates none).

It prints each one's CPU time per simulated second of a run and what it
makes of the target (both cores busy, no other job). CPU times, because the
2-core machine is shared: the wall clock is worth little.

Not in CI (minutes). Run: ``python bench/bench_coverage_car.py [--runs 40]
[--duration 10] [--loop-runs 2] [--risk 1e-2] [--jobs 2 --campaign-runs N]``
(the last times ``run_campaign`` itself on N runs over the 2 cores).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from _common import Stopwatch, children_cpu, process_cpu

TARGET_RUNS = 1000
TARGET_DURATION = 60.0
TARGET_SECONDS = 900.0
CORES = 2


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=40, help="runs of the chunk (default 40)")
    parser.add_argument("--duration", type=float, default=10.0, help="seconds a run")
    parser.add_argument("--loop-runs", type=int, default=2, help="runs one at a time")
    parser.add_argument("--risk", type=float, default=1e-2, help="per-reading risk")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--campaign-runs", type=int, default=0,
                        help="also time run_campaign on this many runs over --jobs processes")
    args = parser.parse_args()

    from cdci_gen.coverage import Campaign, run_campaign
    from cdci_gen.coverage.setup import build_setup

    setup = build_setup("car", risk=args.risk, duration=args.duration)
    setup.observer().run(setup.sample(99, range(1)).readings(0)[:50])  # warm: compile, caches
    run_seconds = args.runs * args.duration
    rows = []

    def row(label: str, cpu: float, seconds: float, note: str = "") -> None:
        rows.append((label, cpu, 1e3 * cpu / seconds, note))

    start = process_cpu()
    sample = setup.sample(0, range(args.runs))
    row("simulate", process_cpu() - start, run_seconds,
        f"{len(sample.groups())} group(s) of runs with the same rows")

    groups: list[tuple[int, float]] = []  # (runs, CPU s) of each group's lockstep

    def lockstep() -> tuple[float, float, list, int]:
        observer = setup.lockstep()
        stopwatch = Stopwatch(process_cpu)
        runner = observer.layout.runner
        runner.propagate_batch = stopwatch.wrap("propagate", runner.propagate_batch)
        start = process_cpu()
        instants, detached = [], 0
        groups.clear()
        for columns, log in sample.groups():
            began = process_cpu()
            result = observer.run(log, keep=True)
            groups.append((columns.size, process_cpu() - began))
            instants.extend(result.instants)
            detached += len(result.detached)
            for column in result.detached:  # as a campaign does: rerun alone
                setup.observer().run(sample.readings(int(columns[column])))
        return process_cpu() - start, stopwatch.total["propagate"], instants, detached

    cpu, propagate, with_memory, detached = lockstep()
    row("observe, lockstep", cpu, run_seconds,
        f"propagate {100 * propagate / cpu:.0f} %, {detached} run(s) left it (rerun alone, "
        "included)")
    by_group = ", ".join(f"{n}: {1e3 * c / (n * args.duration):.0f}" for n, c in groups)
    print(f"lockstep of each group (runs: ms / run-s; campaign.LOCKSTEP_FROM sets the "
          f"smallest): {by_group}")

    loop = min(args.loop_runs, args.runs)
    if loop:
        start = process_cpu()
        for column in range(loop):
            setup.observer().run(sample.readings(column))
        row("observe, one run at a time (baseline)", process_cpu() - start,
            loop * args.duration, f"{loop} run(s)")

    from cdci_gen.coverage.campaign import run_chunk

    chunk = Campaign("car", runs=args.runs, risk=args.risk, duration=args.duration)
    chunk.setup().observer().run(sample.readings(0)[:50])  # warm its own setup
    start = process_cpu()
    tally = run_chunk(chunk, range(args.runs))
    row("campaign chunk (run_chunk)", process_cpu() - start, run_seconds,
        f"simulate included; {tally.detached} run(s) left a lockstep")

    scenario = setup.scenario
    setup.scenario = scenario.with_horizon(None)
    cpu, propagate, without, _ = lockstep()
    setup.scenario = scenario
    same = len(without) == len(with_memory) and all(
        np.array_equal(a.lower, b.lower) and np.array_equal(a.upper, b.upper)
        and np.array_equal(a.risk, b.risk) for a, b in zip(with_memory, without, strict=True)
    )
    row("observe, lockstep, horizons off", cpu, run_seconds,
        f"propagate {100 * propagate / cpu:.0f} %; estimates and risks "
        + ("the same" if same else "DIFFERENT (windows chosen at this risk)"))

    print(f"car coverage, {args.runs} runs of {args.duration:g} s in one chunk, risk "
          f"{args.risk:g}, aware rule, uniform errors; CPU time (this process)")
    print(f"{'':40}{'CPU s':>9}{'ms / run-s':>12}")
    for label, cpu, per, note in rows:
        print(f"{label:40}{cpu:9.2f}{per:12.1f}  {note}")
    budget = 1e3 * TARGET_SECONDS * CORES / (TARGET_RUNS * TARGET_DURATION)
    simulate, observe, off = rows[0][2], rows[1][2], rows[-1][2]
    chunk_row = rows[-2][2]
    for label, per in (("today", simulate + observe), ("campaign chunk", chunk_row),
                       ("horizons skipped", simulate + off)):
        wall = per * 1e-3 * TARGET_RUNS * TARGET_DURATION / CORES
        print(f"target {TARGET_RUNS} runs of {TARGET_DURATION:g} s on {CORES} cores in "
              f"{TARGET_SECONDS:.0f} s ({budget:.0f} ms / run-s): {label} {per:.1f} ms / run-s, "
              f"about {wall:.0f} s ({wall / TARGET_SECONDS:.1f}x the target)")
    if args.campaign_runs:
        campaign = Campaign("car", runs=args.campaign_runs, risk=args.risk,
                            duration=args.duration)
        start, children = time.perf_counter(), children_cpu()
        report = run_campaign(campaign, jobs=args.jobs)
        wall = time.perf_counter() - start
        workers = children_cpu() - children
        print(f"run_campaign: {args.campaign_runs} runs of {args.duration:g} s on {args.jobs} "
              f"process(es): {wall:.1f} s wall, workers' CPU "
              f"{1e3 * workers / (args.campaign_runs * args.duration):.1f} ms / run-s, "
              f"{'claims met' if report.met else 'OVERCLAIMED'}")


if __name__ == "__main__":
    main()
