"""Benchmark: batched propagate (one C call for N boxes) against row by row (issue 11).

For N = 1, 100 and 10 000 railway boxes on the study's track (random
positions, speeds, slopes and traction forces; 0.1 s of simulated time each,
an observer step), prints the time of

- ``pred.propagate`` on (N, n) arrays: one ``cdci_propagate_batch`` call;
- ``runner.propagate_batch``: the same through a BoxRunner (flat boxes);
- row by row, ``runner.propagate`` per box (the observer's per-box call, the
  fastest per-row path), and ``pred.propagate`` per row on (n,) arrays
  (what an (N, n) batch cost before: integrated row by row);

and checks the batched rows equal the row-by-row results bit for bit.

Run: ``python bench/bench_batch_propagate.py [--repeat 3]``
"""

from __future__ import annotations

import argparse

import numpy as np

from _common import railway_log, timed

THETA = np.array([816.0, 4.82, 0.23508, 0.013608, 10.0])
T1 = 0.1  # s per box: an observer step between readings


def boxes(rows: int, seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo = np.column_stack(
        [rng.uniform(0.0, 3000.0, rows), rng.uniform(5.0, 60.0, rows),
         rng.uniform(-0.02, 0.02, rows)]
    )
    width = rng.uniform(0.0, 0.5, (rows, 3)) * [10.0, 0.2, 0.001]
    fj = rng.uniform(50.0, 150.0, rows)
    theta = np.tile(THETA, (rows, 1))
    return np.column_stack([lo, lo + width, fj, fj + 5.0, theta, theta])


def best(repeat: int, job) -> tuple[float, object]:
    """The best wall seconds of ``repeat`` runs of ``job``, and its result."""
    timing = timed(job, repeat)
    return timing.best, timing.result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    log = railway_log()
    pred, track = log.predictor, log.tables
    runner = pred.box_runner(track)
    print(f"railway, {T1} s per box; best of {args.repeat} (ms)")
    print(f"   {'N':>6s} {'pred batch':>11s} {'runner batch':>13s} {'runner rows':>12s} "
          f"{'pred rows':>10s} {'speedup':>8s}  bit for bit")
    for rows in (1, 100, 10_000):
        b = boxes(rows)
        parts = np.split(b, [3, 6, 7, 8, 13], axis=1)
        t_pred, (lo, hi) = best(
            args.repeat, lambda parts=parts: pred.propagate(0.0, T1, *parts, track)
        )
        t_runner, batch = best(args.repeat, lambda b=b: runner.propagate_batch(0.0, T1, b))
        t_rows, one = best(
            args.repeat, lambda b=b: [runner.propagate(0.0, T1, box) for box in b.tolist()]
        )

        def pred_rows(parts=parts, rows=rows):
            return [pred.propagate(0.0, T1, *(p[k] for p in parts), track) for k in range(rows)]

        t_pred_rows, _ = best(1 if rows > 100 else args.repeat, pred_rows)
        same = np.array_equal(batch, np.array(one)) and np.array_equal(np.hstack([lo, hi]), batch)
        print(f"   {rows:6d} {t_pred * 1e3:11.2f} {t_runner * 1e3:13.2f} {t_rows * 1e3:12.2f} "
              f"{t_pred_rows * 1e3:10.2f} {t_rows / t_runner:7.2f}x  {same}")
    print("   speedup: runner rows / runner batch (same C integrator, per-row Python removed)")


if __name__ == "__main__":
    main()
