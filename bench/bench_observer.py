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

Run: ``.venv/bin/python bench/bench_observer.py [--repeat N] [--validated]``
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.stats import norm

from _common import Stopwatch, railway_log, timed

TARGET_SECONDS = 0.3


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
    args = parser.parse_args()
    if args.validated:
        compare_validated(args.repeat)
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
