"""Benchmark of the vessel study (`cdci-gen demo vessel`) on a 2-core machine.

Prints, in one process:

- the whole-run CPU time of the CIO (aware rule, the observer's batch API) and
  of the EKF (filterpy) on the demo's log (seed 0, 200 s, 2001 instants),
  best of 3, and their ratio; the EKF's per-seed time in a Monte Carlo
  batch (:meth:`~cdci_gen.baselines.ekf.EKFBaseline.run_batch`);
- the predictor's propagation per simulated second on the compiled path:
  every step of the CIO's run (its corrected box at each instant to the next
  instant, the inputs held as the log says) through ``Predictor.propagate``,
  its total over the 200 simulated seconds; and one step on the numpy path
  for the ratio;
- the CPU seconds of the demo's parts and its projected wall time on two
  idle cores for ``--seeds`` / ``--cio-seeds``, with the load average.

Run: ``python bench/bench_vessel.py [--seeds 100] [--cio-seeds 10]``.
"""

from __future__ import annotations

import argparse
import os

from cdci_gen.cli.demo import BLAS_THREAD_VARIABLES

from _common import timed

for _variable in BLAS_THREAD_VARIABLES:  # as the demo does, before numpy loads
    os.environ.setdefault(_variable, "1")

from cdci_gen import load_predictor  # noqa: E402
from cdci_gen.emit.locate import find_predictor  # noqa: E402
from cdci_gen.observer import Observer, Reading  # noqa: E402
from cdci_gen.studies.common import Batch  # noqa: E402
from cdci_gen.studies.vessel.simulate import draw_readings, log_rows  # noqa: E402
from cdci_gen.studies.vessel.study import (  # noqa: E402
    EKF_BATCH_SEEDS,
    Task,
    VesselStudy,
)

REPEATS = 3


def best(function, repeat: int = REPEATS) -> float:
    """Best CPU seconds of ``repeat`` calls (this process; the machine is shared, so CPU
    time, not wall time, says what the code costs)."""
    return timed(function, repeat).best_cpu


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (1 min), {five:.2f} (5 min)"


def propagation(study: VesselStudy) -> tuple[float, float, int]:
    """(compiled seconds per simulated second, numpy seconds per simulated second, steps)."""
    readings = draw_readings(study.truth, 0)
    rows = log_rows(study.truth, readings)
    result = Observer(study.predictor, study.scenario).run(Reading(*r) for r in rows)
    scenario = study.scenario
    names = study.predictor.parameters
    th_lo = [scenario.parameters[q].lower for q in names]
    th_hi = [scenario.parameters[q].upper for q in names]
    inputs = [(t, c, lo, hi) for t, c, lo, hi, _ in rows if c in ("tau_u", "tau_r")]
    held = {}
    steps = []
    cursor = 0
    for k in range(result.times.size - 1):
        t0, t1 = float(result.times[k]), float(result.times[k + 1])
        while cursor < len(inputs) and inputs[cursor][0] <= t0:
            held[inputs[cursor][1]] = inputs[cursor][2:]
            cursor += 1
        u_lo = [held["tau_u"][0], held["tau_r"][0]]
        u_hi = [held["tau_u"][1], held["tau_r"][1]]
        steps.append((t0, t1, result.lower[k], result.upper[k], u_lo, u_hi))
    simulated = float(result.times[-1] - result.times[0])

    def run(predictor, chosen):
        for t0, t1, lo, hi, u_lo, u_hi in chosen:
            predictor.propagate(t0, t1, lo, hi, u_lo, u_hi, th_lo, th_hi)

    compiled = best(lambda: run(study.predictor, steps)) / simulated
    numpy_path = load_predictor(
        find_predictor(study.model_file, study.namespace["model"]), compile=False
    )
    sample = steps[:: max(1, len(steps) // 5)][:5]
    step_time = sum(s[1] - s[0] for s in sample)
    numpy_seconds = best(lambda: run(numpy_path, sample), 1) / step_time
    return compiled, numpy_seconds, len(steps)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=100)
    parser.add_argument("--cio-seeds", type=int, default=10)
    args = parser.parse_args()
    print(f"vessel bench ({load()})")
    building = timed(VesselStudy)
    study, build = building.result, building.best_cpu
    instants = study.truth.times.size
    cio = best(lambda: study.estimate(Task("cio-aware", 0)))
    ekf = best(lambda: study.estimate(Task("ekf", 0)))
    print(f"whole run on the demo's log ({instants} instants, 200 s), CPU, best of {REPEATS}:")
    print(f"  CIO (aware)  {cio:7.3f} s  ({1e3 * cio / instants:.2f} ms per instant)")
    print(f"  EKF          {ekf:7.3f} s  ({1e3 * ekf / instants:.2f} ms per instant)")
    print(f"  CIO / EKF    {cio / ekf:7.2f}")
    batch = Batch("ekf", tuple(range(EKF_BATCH_SEEDS)))
    per_seed = best(lambda: study.batch_misses(batch), 1) / EKF_BATCH_SEEDS
    print(f"  EKF batch of {EKF_BATCH_SEEDS}: {per_seed:.3f} s a seed ({ekf / per_seed:.1f}x less)")
    compiled, numpy_seconds, steps = propagation(study)
    print(f"propagation (CPU), the CIO run's {steps} steps through Predictor.propagate:")
    print(f"  compiled path  {1e3 * compiled:8.2f} ms per simulated second")
    print(
        f"  numpy path     {1e3 * numpy_seconds:8.1f} ms per simulated second "
        f"(5 steps; {numpy_seconds / compiled:.0f}x the compiled)"
    )
    others = [best(lambda m=m: study.estimate(Task(m, 1)), 1) for m in ("cio-paper", "guaranteed")]
    total = build + 2 * cio + ekf + sum(others) + args.seeds * per_seed + args.cio_seeds * cio
    print(
        f"demo projection: build {build:.1f} s CPU, runs {2 * cio + ekf + sum(others):.1f} s, "
        f"Monte Carlo {args.seeds} EKF + {args.cio_seeds} CIO "
        f"{args.seeds * per_seed + args.cio_seeds * cio:.1f} s: "
        f"~{total:.0f} s CPU, ~{total / 2:.0f} s wall on 2 idle cores (+ outage, figures)"
    )
    print(f"({load()} at the end)")


if __name__ == "__main__":
    main()
