"""Benchmark: the CIO on the car study's drives, CPU per simulated second and risk over time.

For each drive of the car study (``cdci_gen.studies.car``: urban with two
full stops, country road, highway; 600 s each unless ``--duration``), the
log is simulated (CommonRoad's ``vehicle_dynamics_st`` as the truth; not
timed), then the CIO of the built-in ``car`` scenario runs on it, timed by
the thread's CPU clock (``time.thread_time``; the predictor is compiled and
the observer warmed on the first 0.1 s of the log before). Printed per drive:

- CPU seconds of the CIO per simulated second, and per estimate instant;
- the reported risk of every state at t = 1, 10, 60 s and at the end, and
  the largest risk in the second minute and in the last minute;
- the share of instants after 10 s at which each state meets its
  objective, and the misses of the truth (psi modulo 2 pi).

Each log is run twice, in the same process: the selection-aware rule alone
(the paper's CIO, the baseline) and the built-in scenario with its finite
memory (``models/car.py`` ``MEMORY``; issue 19's targets: risks that do not
grow with the log, at <= 0.5 CPU-s per simulated second, <= 0.1 for the
rule alone), with the ratio of their CPU times and the median widths after
10 s. The load average is printed at the start and the end; on a shared
machine compare CPU times measured in the same run.

With ``--bounds STATE=LO,HI`` (repeatable) a third observer runs: the
finite memory with those certain bounds in place of the scenario's (how
the widths depend on them: ``cdci-gen check car`` shows beta's and
psi_dot's are operating assumptions, docs/car-study.md).

Run: ``python bench/bench_car.py [--drives urban,country,highway] [--duration 600]
[--bounds beta=-0.8,0.8]``
"""

from __future__ import annotations

import argparse
import os
import warnings

import numpy as np

from cdci_gen.observer import Observer
from cdci_gen.studies.car.simulate import DRIVES, STATES
from cdci_gen.studies.car.study import PERIODS, CarStudy, observer_estimate

from _common import thread_cpu, timed

CHECKPOINTS = (1.0, 10.0, 60.0)
"""Times (s) of the risk table, besides the end."""


def risk_row(times: np.ndarray, risk: np.ndarray, t: float) -> np.ndarray:
    """The risks at the last instant at or before t."""
    k = int(np.searchsorted(times, t + 1e-9, side="right")) - 1
    return risk[max(k, 0)]


def window_max(times: np.ndarray, risk: np.ndarray, start: float, end: float) -> np.ndarray:
    """Per state, the largest risk reported in (start, end]."""
    inside = (times > start) & (times <= end)
    return risk[inside].max(axis=0) if inside.any() else np.full(risk.shape[1], np.nan)


SETTINGS = {
    "rule alone": lambda scenario: scenario.with_horizon(None),
    "finite memory": lambda scenario: scenario,
}
"""The two observers timed on each log: the selection-aware rule alone (the
paper's CIO), and the built-in scenario as it is, finite memory included."""


def bench_drive(drive: str, duration: float, bounds: dict | None = None) -> None:
    study = CarStudy(drive, duration=duration)
    log = study.log()
    warm = [r for r in log if r.time <= 0.1]
    Observer(study.predictor, study.scenario).run(warm)  # compile, caches
    baseline = None
    settings = dict(SETTINGS)
    if bounds:
        label = ", ".join(f"{k} in [{lo:g}, {hi:g}]" for k, (lo, hi) in bounds.items())
        settings[f"finite memory, {label}"] = (
            lambda scenario: scenario.with_bounds({**scenario.bounds, **bounds}))
    for name, setting in settings.items():
        scenario = setting(study.scenario)
        timing = timed(lambda scenario=scenario: Observer(study.predictor, scenario).run(log),
                       cpu=thread_cpu)
        result, cpu = timing.result, timing.best_cpu
        baseline = cpu if baseline is None else baseline
        report(drive, name, study, scenario, result, cpu, baseline)


def report(drive: str, name: str, study: CarStudy, scenario, result, cpu: float,
           baseline: float) -> None:
    """Print one observer's figures on one drive (CPU, widths, risks over time, misses)."""
    simulated = float(result.times[-1]) if result.times.size else 0.0
    estimate = observer_estimate("cio", result, risk=True)
    misses = estimate.misses(study.truth)
    print(f"\n== {drive}, {name}: {simulated:g} s simulated, {result.times.size} instants"
          + (f", stopped: {result.condition}" if result.condition is not None else ""))
    print(f"CPU {cpu:.2f} s: {cpu / max(simulated, 1e-9):.4f} CPU-s per simulated s, "
          f"{cpu / max(result.times.size, 1) * 1e3:.3f} ms per instant, "
          f"{cpu / max(baseline, 1e-9):.1f}x the rule alone (same run)")
    widths = result.upper - result.lower
    late = result.times > 10.0
    if late.any():
        print(f"{'median w':>10}" + "".join(f"{w:>11.3g}" for w in np.median(widths[late], axis=0))
              + "   (after 10 s)")
    header = f"{'t (s)':>10}" + "".join(f"{s:>11}" for s in STATES)
    print("reported risk")
    print(header)
    times, risk = result.times, result.risk
    marks = [t for t in CHECKPOINTS if t <= simulated] + [simulated]
    for t in marks:
        print(f"{t:>10g}" + "".join(f"{r:>11.3g}" for r in risk_row(times, risk, t)))
    if simulated >= 180.0:
        for label, (a, b) in (("max 60-120", (60.0, 120.0)),
                              ("max last 60", (simulated - 60.0, simulated))):
            print(f"{label:>10}" + "".join(f"{r:>11.3g}" for r in window_max(times, risk, a, b)))
    objectives = scenario.objectives
    late = times > 10.0
    print(f"{'met >10 s':>10}" + "".join(
        f"{np.mean(risk[late, i] <= 1 - objectives[s]):>11.0%}" if late.any() else f"{'-':>11}"
        for i, s in enumerate(STATES)))
    print(f"{'misses':>10}" + "".join(f"{misses[s]:>11d}" for s in STATES)
          + f"   ({', '.join(PERIODS)} modulo 2 pi)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--drives", default=",".join(DRIVES))
    parser.add_argument("--duration", type=float, default=600.0)
    parser.add_argument("--bounds", action="append", default=[], metavar="STATE=LO,HI",
                        help="also run the finite memory with this certain bound in place of "
                        "the scenario's (repeatable; default: none)")
    args = parser.parse_args()
    bounds = {}
    for spec in args.bounds:
        state, _, pair = spec.partition("=")
        lo, hi = (float(v) for v in pair.split(","))
        bounds[state] = (lo, hi)
    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for drive in args.drives.split(","):
            bench_drive(drive, args.duration, bounds)
    print(f"\nload average at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
