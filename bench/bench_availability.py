"""Benchmark: how many runs of a built-in model end diverged, and what a restart keeps.

For each model, per-reading risk and log length, ``--seeds`` logs from
``cdci_gen.simulate`` (uniform errors) go through ``Observer`` with the
model file's own scenario (objectives 1 - 1e-4 for the vessel), as
``cdci-gen simulate`` then ``cdci-gen observe`` would. Printed per setting:

- **stopped before**: runs that ended at a divergence before restarts
  existed, i.e. runs with a restart or a condition now (the code is the
  same up to the first divergence, so this is the old count, measured in
  the same run);
- **stopped now**: runs that still end with a condition (a divergence no
  restart could end, or another condition);
- restarts per run, the first divergence's time (median), and the share
  of the log's instants with an estimate before (up to the first
  divergence) and now;
- **misses / expected**: the truth outside an interval (the heading on the
  circle) against the sum of the claimed risks, over every state and
  instant of the setting: the restarts' claims audited.

Run: ``.venv/bin/python bench/bench_availability.py [--seeds 50] [--jobs 2]
[--models vessel,car]`` (the defaults: the vessel at 1e-2 and 1e-4, 120 s
and 600 s, 50 seeds; the car at 1e-2 over 120 s, 10 seeds, and at 1e-4 over
30 s, 4 seeds, its finite memory being costly there). CPU seconds are the
workers' own; the load average is printed.

Measured figures (session 4, load average 12-13): docs/observer.md, "Faults".
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from cdci_gen import load_predictor, simulate
from cdci_gen.builtin import model_file
from cdci_gen.logs import Reading
from cdci_gen.model import load_model_file
from cdci_gen.observer import Observer


@dataclass(frozen=True)
class Setting:
    model: str
    risk: float
    duration: float
    seeds: int


DEFAULT = {
    "vessel": [Setting("vessel", r, d, 50) for r in (1e-2, 1e-4) for d in (120.0, 600.0)],
    "car": [Setting("car", 1e-2, 120.0, 10), Setting("car", 1e-4, 30.0, 4)],
}

_CACHE: dict[str, tuple] = {}
"""A worker's predictor and scenario per model (loaded once)."""


def _observer_parts(model: str):
    if model not in _CACHE:
        _CACHE[model] = (load_predictor(model),
                         load_model_file(model_file(model))["scenario"])
    return _CACHE[model]


def one_run(setting: Setting, seed: int) -> dict:
    """Simulate and observe one log; what the table needs of it."""
    start = time.process_time()
    run = simulate(setting.model, duration=setting.duration, seed=seed, risk=setting.risk)
    predictor, scenario = _observer_parts(setting.model)
    readings = [Reading(*row) for row in run.rows]
    sensors = {sensor.name for sensor in scenario.sensors}
    instants = len({r.time for r in readings if r.channel in sensors})
    observer = Observer(predictor, scenario)
    result = observer.run(readings)
    periods = {s.state: s.period for s in scenario.sensors if s.state and s.period}
    k = np.searchsorted(run.times, result.times - 1e-9)
    misses, expected = 0, 0.0
    for i, state in enumerate(result.states):
        truth = run.truth[state][k]
        lo, hi = result.lower[:, i], result.upper[:, i]
        if state in periods:  # on the circle: the copy nearest the interval
            p = periods[state]
            truth = truth + p * np.round(((lo + hi) / 2 - truth) / p)
        misses += int(((truth < lo) | (truth > hi)).sum())
        expected += float(np.minimum(result.risk[:, i], 1.0).sum())
    first = result.restarts[0][0].time if result.restarts else (
        result.condition.time if result.condition is not None else None)
    before = len(result.times) if first is None else int((result.times < first).sum())
    return {
        "stopped_before": first is not None,
        "stopped_now": result.condition is not None,
        "condition": None if result.condition is None else result.condition.kind,
        "restarts": len(result.restarts),
        "first": first,
        "instants": instants,
        "estimates_before": before,
        "estimates_now": len(result.times),
        "misses": misses,
        "expected": expected,
        "cpu": time.process_time() - start,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", default="vessel,car")
    parser.add_argument("--seeds", type=int, default=None,
                        help="seeds per setting (default: 50 for the vessel, fewer for the car)")
    parser.add_argument("--durations", default=None, help="comma-separated seconds")
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    settings = []
    for model in args.models.split(","):
        for s in DEFAULT[model]:
            durations = ([float(d) for d in args.durations.split(",")] if args.durations
                         else [s.duration])
            for d in durations:
                settings.append(Setting(model, s.risk, d, args.seeds or s.seeds))
    settings = list(dict.fromkeys(settings))
    print(f"load average at start: {os.getloadavg()[0]:.1f}")
    tasks = [(s, seed) for s in settings for seed in range(s.seeds)]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        results = list(pool.map(one_run, *zip(*tasks, strict=True), chunksize=1))
    by: dict[Setting, list[dict]] = {}
    for (setting, _), out in zip(tasks, results, strict=True):
        by.setdefault(setting, []).append(out)
    header = ("model   risk   dur(s)  runs  stopped before  stopped now  restarts/run  "
              "first divergence (median s)  instants with an estimate before / now  "
              "misses / expected  CPU s a run")
    print(header)
    for setting, outs in by.items():
        firsts = [o["first"] for o in outs if o["first"] is not None]
        instants = sum(o["instants"] for o in outs)
        share_before = sum(o["estimates_before"] for o in outs) / instants
        share_now = sum(o["estimates_now"] for o in outs) / instants
        kinds = sorted({o["condition"] for o in outs if o["condition"]})
        print(f"{setting.model:7s} {setting.risk:5.0e}  {setting.duration:6.0f}  "
              f"{len(outs):4d}  {sum(o['stopped_before'] for o in outs):14d}  "
              f"{sum(o['stopped_now'] for o in outs):11d}"
              f"{' (' + ','.join(kinds) + ')' if kinds else ''}  "
              f"{statistics.mean(o['restarts'] for o in outs):12.1f}  "
              f"{(statistics.median(firsts) if firsts else math.nan):27.2f}  "
              f"{share_before:20.1%} / {share_now:.1%}  "
              f"{sum(o['misses'] for o in outs):8d} / {sum(o['expected'] for o in outs):.1f}  "
              f"{statistics.mean(o['cpu'] for o in outs):10.2f}")
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
