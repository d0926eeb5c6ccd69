"""Time per call of best_combination for n = 2..7, against a naive baseline.

Run: ``.venv/bin/python bench/bench_combination.py [--quick]``

Prints, per number of inputs n, the time per call (best of several repeats,
microseconds) of

* ``naive``: the paper's enumeration done directly with CI operators (every
  subset, operation sequence and ordering), the baseline, measured in the
  same run (n <= 5; beyond that it takes seconds a call);
* ``python`` / ``numpy``: the precomputed table evaluated in pure Python or
  vectorised with numpy (``best_combination`` picks python for
  n <= PYTHON_MAX_N);
* ``default``, ``aware``, ``extended``: the public call as the observer
  makes it (same risks every call, so the per-risks plan is cached);
* ``new r``, ``new r aw``: default and aware with different risks at every
  call (the plan is recomputed);

then an observer-like workload: 3000 calls with n = 2 or 3 (a 601-instant
railway run), and a comparison of ``search="extended"`` (relaxed
intersections added) with the paper's search on random readings (the table
of docs/correction.md). Targets (issue 2): < 1 ms a call for n <= 4,
< 10 ms for n = 5; the 3000 calls well under the 0.3 s budget of a whole run.
"""

from __future__ import annotations

import argparse
import itertools
import random
import timeit

import cdci_gen.algebra.combination as combination
from cdci_gen.algebra import CI, best_combination

from _common import per_call, timed

RISKS = (3e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4)  # a prediction and sensors (railway)
OBJECTIVE = 1 - 1e-6


def naive_best(intervals, objective):
    """The paper's search done literally with CI operators (the baseline)."""
    threshold = combination.objective_threshold(objective)
    best = None
    n = len(intervals)
    for size in range(1, n + 1):
        for perm in itertools.permutations(range(n), size):
            for ops in itertools.product("&|", repeat=size - 1):
                acc = intervals[perm[0]]
                for op, j in zip(ops, perm[1:], strict=True):
                    acc = (acc & intervals[j]) if op == "&" else (acc | intervals[j])
                    if acc.is_empty:
                        break
                if not acc.is_empty and acc.risk <= threshold:
                    if best is None or acc.width < best.width:
                        best = acc
    return best


def make_inputs(rng: random.Random, n: int) -> list[CI]:
    out = []
    for i in range(n):
        lo = rng.uniform(0.0, 0.5)
        out.append(CI.from_risk(lo, lo + rng.uniform(0.8, 1.2), RISKS[i]))
    return out


def auto_per_call(fn, repeat: int) -> float:
    """Seconds per call, best of ``repeat`` timings of an auto-sized loop."""
    number, _ = timeit.Timer(fn).autorange()
    return per_call(fn, max(1, number // 4), repeat)


def fresh_risks(intervals, selection: str, repeat: int) -> float:
    """Seconds per call when every call brings new risks (the plan cache misses)."""
    pool = [
        [CI.from_risk(iv.lower, iv.upper, iv.risk * (1 + 1e-9 * k)) for iv in intervals]
        for k in range(5000)  # more variants than the plan cache holds
    ]
    number = 200 if len(intervals) <= 5 else 10
    batches = iter(range(0, len(pool), number))

    def run():
        start = next(batches)
        for ivs in pool[start : start + number]:
            best_combination(ivs, OBJECTIVE, selection=selection)

    return timed(run, repeat).best / number


def forced_path(python_max_n: int, intervals, **options):
    def call():
        saved = combination.PYTHON_MAX_N
        combination.PYTHON_MAX_N = python_max_n
        try:
            return best_combination(intervals, OBJECTIVE, **options)
        finally:
            combination.PYTHON_MAX_N = saved

    return call


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    args = parser.parse_args()
    repeat = 3 if args.quick else 7
    rng = random.Random(2013)
    print(f"best_combination, objective 1 - 1e-6, risks {RISKS[0]:g} then 1e-4; µs per call")
    header = (
        "n",
        "cands",
        "naive",
        "python",
        "numpy",
        "default",
        "aware",
        "extended",
        "new r",
        "new r aw",
        "speedup",
    )
    print("".join(f"{h:>10}" for h in header))
    for n in range(2, 8):
        ivs = make_inputs(rng, n)
        cands = len(combination.candidate_table(n).exprs)
        row = {"n": n, "cands": cands}
        row["naive"] = (
            auto_per_call(lambda ivs=ivs: naive_best(ivs, OBJECTIVE), repeat) if n <= 5 else None
        )
        row["python"] = auto_per_call(forced_path(99, ivs), repeat)
        row["numpy"] = auto_per_call(forced_path(0, ivs), repeat)
        row["default"] = auto_per_call(lambda ivs=ivs: best_combination(ivs, OBJECTIVE), repeat)
        row["aware"] = auto_per_call(
            lambda ivs=ivs: best_combination(ivs, OBJECTIVE, selection="aware"), repeat
        )
        row["extended"] = auto_per_call(
            lambda ivs=ivs: best_combination(ivs, OBJECTIVE, search="extended"), repeat
        )
        row["new r"] = fresh_risks(ivs, "paper", repeat)
        row["new r aw"] = fresh_risks(ivs, "aware", repeat)
        row["speedup"] = None if row["naive"] is None else row["naive"] / row["default"]
        cells = []
        for h in header:
            v = row[h]
            if v is None:
                cells.append(f"{'-':>10}")
            elif h in ("n", "cands"):
                cells.append(f"{v:>10d}")
            elif h == "speedup":
                cells.append(f"{v:>9.0f}x")
            else:
                cells.append(f"{v * 1e6:>10.1f}")
        print("".join(cells))

    workload = []
    for k in range(3000):
        n = 2 if k % 5 else 3
        ivs = make_inputs(rng, n)
        workload.append((ivs, 1 - 1e-4 if n == 2 else 1 - 1e-6))
    for selection in ("paper", "aware"):

        def run(selection=selection):
            for ivs, objective in workload:
                best_combination(ivs, objective, selection=selection)

        t = timed(run, repeat).best
        print(
            f"observer-like workload, 3000 calls (n = 2 and 3), selection={selection!r}: "
            f"{t * 1e3:.1f} ms ({t / 3000 * 1e6:.1f} µs a call)"
        )

    print()
    kofn_table(rng, draws=100 if args.quick else 400)


KOFN_CASES = (  # n, risk of each reading, objective
    (3, 1e-3, 1 - 1e-6),
    (4, 1e-3, 1 - 1e-6),
    (4, 1e-2, 1 - 1e-5),
    (5, 1e-3, 1 - 1e-7),
    (5, 1e-2, 1 - 1e-4),
    (6, 1e-3, 1 - 1e-8),
    (7, 1e-4, 1 - 1e-12),
)


def kofn_table(rng: random.Random, draws: int) -> None:
    """Extended vs paper search on readings of one truth, window width 1."""
    print(f"search='extended' vs 'paper', {draws} draws of n readings [e - 0.5, e + 0.5],")
    print("e uniform in [-0.5, 0.5] (all hold the truth 0); widths relative to one reading")
    header = ("n", "risk", "objective", "narrower", "w paper", "w ext", "µs paper", "µs ext")
    print("".join(f"{h:>11}" for h in header))
    for n, risk, objective in KOFN_CASES:
        rows = []
        for _ in range(draws):
            centres = [rng.uniform(-0.5, 0.5) for _ in range(n)]
            rows.append([CI.from_risk(c - 0.5, c + 0.5, risk) for c in centres])
        narrower, w_paper, w_ext = 0, 0.0, 0.0
        for ivs in rows:
            paper, _ = best_combination(ivs, objective)
            ext, _ = best_combination(ivs, objective, search="extended")
            narrower += ext.width < paper.width
            w_paper += paper.width / draws
            w_ext += ext.width / draws
        first = rows[0]
        t_paper = auto_per_call(lambda ivs=first, b=objective: best_combination(ivs, b), 3)
        t_ext = auto_per_call(
            lambda ivs=first, b=objective: best_combination(ivs, b, search="extended"), 3
        )
        print(
            f"{n:>11d}{risk:>11.0e}{'1-' + format(1 - objective, '.0e'):>11}"
            f"{narrower / draws:>10.0%} {w_paper:>11.3f}{w_ext:>11.3f}"
            f"{t_paper * 1e6:>11.0f}{t_ext * 1e6:>11.0f}"
        )


if __name__ == "__main__":
    main()
