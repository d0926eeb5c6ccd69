"""Benchmark: the 600-s railway log through the observer's batch API vs filterpy's EKF.

The study's log (601 instants, 5 sensors, an Fj row every second) is run
through :meth:`cdci_gen.observer.Observer.run` and through the study's EKF
baseline (filterpy's ``ExtendedKalmanFilter``) on the same readings, in the
same process. Prints the time per run of each (best and median of several),
the ratio, the target (under 0.3 s per observer run), and where the
observer's time goes (the predictor's ``propagate`` and ``derived`` calls,
through its box runner, versus the observer's own bookkeeping and search).

Run: ``.venv/bin/python bench/bench_observer.py [--repeat N]``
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
    args = parser.parse_args()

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


if __name__ == "__main__":
    main()
