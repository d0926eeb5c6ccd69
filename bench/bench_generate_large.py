"""Benchmark: generating a model whose rhs has thousands of terms (issue 13).

The rhs ``sum(sin(k*x)/k for k in 1..N)`` of a one-state model, for N = 300
(the size that generated before the IR was balanced and its hashes cached:
the baseline of this run), 1000 and 10 000 (which raised RecursionError).
Each size runs ``cdci-gen generate`` in a fresh process; the benchmark
prints its wall time, its peak resident memory, the time per term and the
ratio of time per term to the baseline's (about 1 when generation grows
linearly in the number of terms), and checks the generated bounds on one
box against the rate sampled on the face.

Run: ``.venv/bin/python bench/bench_generate_large.py [--sizes 300,1000,10000]``
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

from _common import timed

MODEL = '''\
"""One state, an rhs of {n} terms."""

import sympy as sp

from cdci_gen import Model

x = sp.Symbol("x")
# sp.Add of all terms at once: Python's sum() re-flattens the sum at each +
terms = (sp.sin(k * x) / k for k in range(1, {n} + 1))
model = Model(name="sum{n}", states=[x], rhs=[sp.Add(*terms)])
'''

CHILD = textwrap.dedent(
    """
    import resource, sys
    from cdci_gen.emit import generate
    from cdci_gen.model import load_model_file
    path = generate(load_model_file(sys.argv[1])["model"], sys.argv[2], model_path=sys.argv[1])
    print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
    """
)

CHECK = textwrap.dedent(
    """
    import sys
    import numpy as np
    from cdci_gen.runtime import load_predictor
    n = int(sys.argv[2])
    pred = load_predictor(sys.argv[1], compile=False)
    lo, hi = pred.bounds_rhs([0.3], [0.3], [], [], [], [])
    k = np.arange(1, n + 1)
    value = float(np.sum(np.sin(k * 0.3) / k))
    print(lo[0] <= value <= hi[0], hi[0] - lo[0])
    """
)


def _run(n: int, folder: Path) -> tuple[float, float, str]:
    model = folder / f"sum{n}.py"
    model.write_text(MODEL.format(n=n))
    out = folder / "generated"
    timing = timed(lambda: subprocess.run(
        [sys.executable, "-c", CHILD, str(model), str(out)],
        capture_output=True,
        text=True,
        check=True,
    ))
    child, seconds = timing.result, timing.best
    peak_mb = int(child.stdout.split()[-1]) / 1024
    check = subprocess.run(
        [sys.executable, "-c", CHECK, str(out / f"sum{n}.py"), str(n)],
        capture_output=True,
        text=True,
        check=True,
    )
    return seconds, peak_mb, check.stdout.strip()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="300,1000,10000")
    sizes = [int(s) for s in parser.parse_args().sizes.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        baseline = None
        print(f"{'terms':>7} {'time (s)':>9} {'peak (MB)':>10} {'ms/term':>8} {'ratio':>6}  sound")
        for n in sizes:
            seconds, peak_mb, check = _run(n, Path(tmp))
            per_term = seconds / n
            baseline = baseline or per_term
            sound, width = check.split()
            print(
                f"{n:>7} {seconds:>9.1f} {peak_mb:>10.0f} {1e3 * per_term:>8.2f} "
                f"{per_term / baseline:>6.2f}  {sound} (width {float(width):.3g})"
            )


if __name__ == "__main__":
    main()
