"""Benchmark: horizon fusion against today's CIO on the 600-s railway log.

The study's log (seed 0: 601 instants, 5 sensors, an Fj row every second)
runs through :meth:`cdci_gen.observer.Observer.run` with the railway
scenario as it is (the CIO, selection-aware rule) and with horizon fusion
for N in {5, 10, 20} and q in {1, 2} (the default stride, N // 4), plus the
railway demo's setting, in one process. Prints, per setting:

- the whole run's CPU time (``time.process_time``, best of ``--repeat``)
  and its ratio to the CIO's, measured in the same process;
- the cost per instant beyond the CIO: the CPU time spent in the horizons
  (their predictions and corrections, :class:`~cdci_gen.observer.horizon.HorizonFusion`)
  per instant with sensor readings, mean and 95th percentile, from one more
  run timed instant by instant;
- the median width of p (m), v (m/s) and alpha (rad), the median and
  largest reported risk of p and alpha, how many instants report a horizon
  estimate, and how many intervals miss the truth.

Targets (issue 12): at most 5 ms per instant beyond the CIO, a whole run
under 1 s, on the compiled path. CPU times on a shared machine are
inflated by the other processes (the load average is printed): compare the
ratios of one run.

Run: ``python bench/bench_horizon.py [--repeat N]``
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from _common import Stopwatch, process_cpu, railway_log, timed

TARGET_PER_INSTANT_S = 5e-3
TARGET_RUN_S = 1.0
SETTINGS = [(n, q, None) for n in (5, 10, 20) for q in (1, 2)]


def horizon_cost_per_instant(observer, rows) -> np.ndarray:
    """CPU time (s) spent in the observer's horizons at each instant with sensor readings.

    An instant's cost is its correction and the predictions since the
    previous one (the observer calls nothing else of the horizons).
    """
    fusion = observer.engine.horizon
    stopwatch = Stopwatch(process_cpu)
    costs: list[float] = []
    propagate = stopwatch.wrap("propagate", fusion.propagate)
    correct = stopwatch.wrap("correct", fusion.correct)

    def correct_closing_the_instant(*args, **kwargs):
        out = correct(*args, **kwargs)
        costs.append(sum(stopwatch.total.values()))
        stopwatch.reset()
        return out

    fusion.propagate, fusion.correct = propagate, correct_closing_the_instant
    observer.run(rows)
    return np.array(costs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs of each (default 3)")
    args = parser.parse_args()

    from cdci_gen.studies.railway.study import HORIZON

    log = railway_log()
    predictor, scenario, truth, rows = log.predictor, log.scenario, log.truth, log.readings
    values = np.stack([truth.p, truth.v, truth.alpha], axis=1)
    print(
        f"compiled path: {predictor.compiled}; {len(truth.times)} instants; CPU time, "
        f"best of {args.repeat}; load average {os.getloadavg()[0]:.1f}"
    )
    log.observer().run(rows)  # warm-up (compiled library, caches)
    baseline = timed(lambda: log.observer().run(rows), args.repeat).best_cpu

    header = (
        f"{'setting':>14} {'run s':>6} {'x CIO':>6} {'ms/inst':>7} {'p95':>6}"
        f" {'p m':>6} {'v m/s':>6} {'alpha rad':>9}"
        f" {'risk p med/max':>17} {'risk alpha med/max':>19} {'horizon':>7} {'misses':>6}"
    )
    print(header)
    for setting in [None, *SETTINGS, HORIZON]:
        chosen = scenario if setting is None else scenario.with_horizon(*setting)
        timing = timed(lambda chosen=chosen: log.observer(chosen).run(rows), args.repeat)
        seconds, result = timing.best_cpu, timing.result
        if setting is None:
            seconds, name, mean, p95 = baseline, "CIO (aware)", 0.0, 0.0
        else:
            per_instant = horizon_cost_per_instant(log.observer(chosen), rows)
            mean, p95 = per_instant.mean() * 1e3, np.percentile(per_instant, 95) * 1e3
            name = f"N={setting[0]} q={setting[1]}"
            if setting is HORIZON:
                name = f"demo {HORIZON[0]},{HORIZON[1]},s{HORIZON[2]}"
        width = np.median(result.upper - result.lower, axis=0)
        truth_at = values[np.searchsorted(truth.times, result.times)]
        misses = int(np.count_nonzero((truth_at < result.lower) | (truth_at > result.upper)))
        used = sum(1 for row in result.expressions if row[0].startswith("horizon"))
        risk_p, risk_a = result.risk[:, 0], result.risk[:, 2]
        print(
            f"{name:>14} {seconds:6.3f} {seconds / baseline:6.1f} {mean:7.3f} {p95:6.3f}"
            f" {width[0]:6.3f} {width[1]:6.3f} {width[2]:9.6f}"
            f" {np.median(risk_p):8.2e}/{risk_p.max():8.2e}"
            f" {np.median(risk_a):9.2e}/{risk_a.max():9.2e} {used:7d} {misses:6d}"
        )
    print(
        f"targets: <= {TARGET_PER_INSTANT_S * 1e3:.0f} ms per instant beyond the CIO, "
        f"a whole run under {TARGET_RUN_S:.0f} s; load average now {os.getloadavg()[0]:.1f}"
    )


if __name__ == "__main__":
    main()
