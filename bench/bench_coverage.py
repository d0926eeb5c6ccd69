"""Benchmark: railway coverage runs in lockstep vs one run at a time, in the same process.

A coverage campaign (``cdci-gen coverage railway``, aware rule, Gaussian
errors at risk 1e-2, 600-s runs) needs many runs. This bench runs, on the same
drawn data:

- the loop: ``--loop-runs`` runs one at a time through the one-run
  :class:`~cdci_gen.observer.Observer`;
- the lockstep: ``--runs`` runs at once through
  :class:`~cdci_gen.observer.lockstep.LockstepObserver` (one chunk, this
  process), with the CPU time spent in the predictor's batched ``propagate``
  and ``derived`` calls;
- with ``--jobs J`` (J > 1) also the whole campaign machinery,
  ``run_campaign`` of ``--campaign-runs`` runs (default ``--runs``) over J
  worker processes, chunks of ``--chunk`` runs (default the campaign's),
  with the workers' CPU time a run; ``--campaign-runs 10000 --jobs 2`` is
  the target itself.

It prints runs per second of each, the lockstep/loop ratio, and the
extrapolated time of the target (10 000 runs of 600 s under 2 minutes on
2 cores). The lockstep runs' estimates equal the loop's bit for bit
(tests/test_lockstep.py); the bench checks it on the loop's runs too.

Run: ``python bench/bench_coverage.py [--runs 1000] [--loop-runs 20] [--jobs 2
[--campaign-runs 10000]]``
"""

from __future__ import annotations

import argparse
import resource

import numpy as np

from _common import Stopwatch, process_cpu, timed

TARGET_RUNS = 10_000
TARGET_SECONDS = 120.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1000, help="lockstep runs (default 1000)")
    parser.add_argument("--loop-runs", type=int, default=20, help="one-at-a-time runs")
    parser.add_argument("--duration", type=float, default=600.0, help="seconds per run")
    parser.add_argument("--jobs", type=int, default=1, help="also time run_campaign on J processes")
    parser.add_argument("--chunk", type=int, default=None,
                        help="runs per chunk with --jobs (default: the campaign's)")
    parser.add_argument("--campaign-runs", type=int, default=None,
                        help="runs of run_campaign with --jobs (default --runs; 10000: the target)")
    args = parser.parse_args()

    from cdci_gen.coverage import Campaign, run_campaign
    from cdci_gen.coverage.setup import build_setup

    setup = build_setup("railway", law="gaussian", risk=1e-2, duration=args.duration)
    lower, upper = setup.draw(0, range(args.runs))
    setup.observer().run(setup.readings(lower, upper, 0))  # warm: compile, caches

    loop_runs = min(args.loop_runs, args.runs)
    one_by_one = timed(lambda: [setup.observer().run(setup.readings(lower, upper, c))
                                for c in range(loop_runs)])
    alone, loop, loop_cpu = one_by_one.result, one_by_one.best, one_by_one.best_cpu

    observer = setup.lockstep()
    stopwatch = Stopwatch(process_cpu)  # CPU seconds
    spent = stopwatch.total
    runner = observer.layout.runner
    runner.propagate_batch = stopwatch.wrap("propagate", runner.propagate_batch)
    runner.derived_batch = stopwatch.wrap("derived", runner.derived_batch)
    log = setup.lockstep_log(lower, upper)
    in_lockstep = timed(lambda: observer.run(log, keep=True))
    result, lockstep, lockstep_cpu = in_lockstep.result, in_lockstep.best, in_lockstep.best_cpu

    for c, one in enumerate(alone):
        if c in result.detached:
            continue
        rows = [(i, int(np.flatnonzero(i.runs == c)[0])) for i in result.instants]
        assert np.array_equal(np.array([i.lower[j] for i, j in rows]), one.lower)
        assert np.array_equal(np.array([i.upper[j] for i, j in rows]), one.upper)

    loop_rate = loop_runs / loop
    lock_rate = args.runs / lockstep
    print(f"railway, {args.duration:g}-s runs, aware rule, Gaussian errors at risk 1e-2")
    print(f"loop:     {loop_runs:6d} runs in {loop:7.2f} s  {loop_rate:8.1f} runs/s "
          f"({1000 * loop / loop_runs:.0f} ms a run)")
    print(f"lockstep: {args.runs:6d} runs in {lockstep:7.2f} s  {lock_rate:8.1f} runs/s "
          f"({1000 * lockstep / args.runs:.1f} ms a run), x{lock_rate / loop_rate:.1f} the loop; "
          f"{len(result.detached)} run(s) detached")
    other = lockstep_cpu - spent["propagate"] - spent["derived"]
    print(f"  of its CPU time {lockstep_cpu:.2f} s: propagate {spent['propagate']:.2f} s "
          f"(one batched C call a step, "
          f"{1e6 * spent['propagate'] / (args.runs * 2 * args.duration):.1f} us a box), "
          f"derived {spent['derived']:.2f} s (one batched C call an instant), "
          f"lockstep bookkeeping {other:.2f} s")
    print(f"  CPU time a run (less sensitive to other jobs): loop {1000 * loop_cpu / loop_runs:.0f}"
          f" ms, lockstep {1000 * lockstep_cpu / args.runs:.1f} ms, "
          f"x{(loop_cpu / loop_runs) / (lockstep_cpu / args.runs):.1f}")
    print(f"  bit for bit with the loop on its {loop_runs} runs: yes")
    one_core = TARGET_RUNS / lock_rate
    print(f"target: {TARGET_RUNS} runs in {TARGET_SECONDS:.0f} s on 2 cores; "
          f"extrapolated {one_core:.0f} s on 1 core, {one_core / 2:.0f} s on 2")
    if args.jobs > 1:
        runs = args.campaign_runs or args.runs
        campaign = Campaign("railway", runs=runs, law="gaussian", duration=args.duration,
                            chunk=args.chunk)
        report = run_campaign(campaign, jobs=args.jobs)
        workers = resource.getrusage(resource.RUSAGE_CHILDREN)
        workers_cpu = workers.ru_utime + workers.ru_stime
        chunk = len(campaign.chunks(args.jobs)[0])
        print(f"run_campaign on {args.jobs} processes, chunks of {chunk}: "
              f"{runs} runs in {report.wall_time:.2f} s wall, {report.runs_per_second:.1f} runs/s "
              f"(workers' CPU {1000 * workers_cpu / runs:.1f} ms a run): "
              f"{TARGET_RUNS} runs in {TARGET_RUNS / report.runs_per_second:.0f} s at this rate "
              f"(target {TARGET_SECONDS:.0f} s)")


if __name__ == "__main__":
    main()
