"""Benchmark: generation, bounds_rhs, propagate and the vessel's tightness table.

Prints, each with its target and a baseline measured in the same run:

1. generation time per model (``cdci_gen.generate`` into a temporary
   directory, then the compile step of the C path in a fresh cache);
2. ``bounds_rhs`` of the railway on 10^5 boxes in one batched call (target
   under 50 ms), against a plain numpy evaluation of the model's rates at
   10^5 points;
3. ``propagate`` over 1 s of simulated time (target under 0.1 ms for the
   railway on the compiled path), against a plain numpy RK4 loop (100 fixed
   steps) on the same bound system, and the Python Dormand-Prince path;
   then one unbatched ``derived`` call (the railway's slope from an
   acceleration: the observer's per-instant call), compiled against numpy;
4. the vessel's tightness table: mean width of the x and y bound rates
   (upper rate minus lower rate) over random boxes, for the exact method
   (the generated analytic candidates), the paper's decoupled split
   max{u cos psi} - min{v sin psi}, and plain interval arithmetic (the
   natural extension of u cos psi - v sin psi), with the time per batched call;
   then, separately, the vessel generated without analytic candidates (its
   x and y rates from the certified branch-and-bound) on the first 100 boxes.

Run: ``.venv/bin/python bench/bench_predictor.py [--repeat N]``
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
N_BOXES = 100_000
TARGETS = {"railway": 3.0, "vessel": 15.0}
BOUNDS_TARGET = 0.050
PROPAGATE_TARGET = 1e-4
RK4_STEPS = 100
THETA = np.array([816.0, 4.82, 0.23508, 0.013608, 10.0])  # Table 1: M, A, B, C, g
VESSEL_THETA = np.array([200.0, 250.0, 80.0, 50.0, 100.0, 40.0])


def best(repeat: int, job) -> float:
    """Best wall time of ``repeat`` runs of ``job`` (s)."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        job()
        times.append(time.perf_counter() - start)
    return min(times)


def per_call(repeat: int, calls: int, job) -> float:
    """Best, over ``repeat`` rounds, of the mean time of ``calls`` calls (s)."""

    def many():
        for _ in range(calls):
            job()

    return best(repeat, many) / calls


def generation() -> None:
    from cdci_gen import generate, load_predictor
    from cdci_gen.model.loading import load_model_file

    print("1. generation (generate + compile of the C path in a fresh cache)")
    print(f"   {'model':8s} {'generate':>10s} {'compile':>10s} {'total':>10s} {'target':>8s}")
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["CDCI_GEN_CACHE"] = str(Path(tmp) / "cache")
        for name, target in TARGETS.items():
            model = load_model_file(ROOT / "models" / f"{name}.py")["model"]
            start = time.perf_counter()
            path = generate(model, out_dir=tmp, model_path=f"models/{name}.py")
            gen = time.perf_counter() - start
            start = time.perf_counter()
            compiled = load_predictor(path).compiled
            comp = time.perf_counter() - start
            note = "" if compiled else " (no compiler: Python path)"
            print(f"   {name:8s} {gen:9.2f}s {comp:9.2f}s {gen + comp:9.2f}s {target:7.1f}s{note}")
        del os.environ["CDCI_GEN_CACHE"]


def railway_boxes(rng: np.random.Generator, n: int, track_end: float):
    centre = np.column_stack(
        [
            rng.uniform(0.0, track_end - 2000.0, n),
            rng.uniform(0.0, 60.0, n),
            rng.uniform(-0.02, 0.02, n),
        ]
    )
    half = rng.uniform(0.0, 1.0, (n, 3)) * [10.0, 1.0, 0.01]
    x_lo, x_hi = centre - half, centre + half
    x_lo[:, 1] = np.maximum(x_lo[:, 1], 0.0)
    return x_lo, x_hi


def bounds_rhs(repeat: int, railway, tables, track_end: float) -> None:
    rng = np.random.default_rng(1)
    x_lo, x_hi = railway_boxes(rng, N_BOXES, track_end)
    fj_lo = rng.uniform(0.0, 200.0, (N_BOXES, 1))
    fj_hi = fj_lo + 10.0
    th = np.broadcast_to(THETA, (N_BOXES, 5))
    t_bounds = best(repeat, lambda: railway.bounds_rhs(x_lo, x_hi, fj_lo, fj_hi, th, th, tables))
    xs, rs = tables["r"].x, tables["r"].y
    m, a, b, c, g = THETA

    def plain():
        p, v, alpha = x_lo[:, 0], x_lo[:, 1], x_lo[:, 2]
        return (
            v,
            (fj_lo[:, 0] - a - b * v - c * v**2) / m - g * np.sin(alpha),
            np.interp(p, xs, rs) * v,
        )

    t_plain = best(repeat, plain)
    print(f"2. bounds_rhs, railway, {N_BOXES} boxes in one call")
    print(
        f"   bounds_rhs        {t_bounds * 1e3:8.2f} ms   (target < {BOUNDS_TARGET * 1e3:.0f} ms)"
    )
    print(
        f"   numpy rates at {N_BOXES} points (baseline) {t_plain * 1e3:8.2f} ms"
        f"   ratio {t_bounds / t_plain:.1f}"
    )


def rk4(pred, x_lo, x_hi, args, steps: int):
    """Plain numpy RK4 with fixed steps on the bound system (baseline)."""
    n = x_lo.size
    dom_lo, dom_hi = pred.state_domain
    y = np.concatenate([x_lo, x_hi])
    h = 1.0 / steps

    def f(y):
        lo = np.clip(y[:n], dom_lo, dom_hi)
        hi = np.clip(y[n:], dom_lo, dom_hi)
        return np.concatenate(pred.bounds_rhs(lo, hi, *args))

    for _ in range(steps):
        k1 = f(y)
        k2 = f(y + 0.5 * h * k1)
        k3 = f(y + 0.5 * h * k2)
        k4 = f(y + h * k3)
        y = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


def propagate(repeat: int, tables) -> None:
    from cdci_gen import load_predictor

    print("3. propagate over 1 s of simulated time")
    x_lo, x_hi = np.array([-10.0, 0.0, -0.05]), np.array([10.0, 0.1, 0.05])
    args = (np.array([100.0]), np.array([110.0]), THETA, THETA, tables)
    compiled = load_predictor(ROOT / "generated" / "railway.py")
    python = load_predictor(ROOT / "generated" / "railway.py", compile=False)
    t_rk4 = best(repeat, lambda: rk4(python, x_lo, x_hi, args, RK4_STEPS))
    t_py = per_call(repeat, 3, lambda: python.propagate(0.0, 1.0, x_lo, x_hi, *args))
    rows = [("railway, Python Dormand-Prince", t_py)]
    if compiled.compiled:
        t_c = per_call(repeat, 2000, lambda: compiled.propagate(0.0, 1.0, x_lo, x_hi, *args))
        rows.insert(0, ("railway, compiled (one C call)", t_c))
    else:
        print("   (no C compiler: no compiled path)")
    print(f"   numpy RK4, {RK4_STEPS} fixed steps (baseline) {t_rk4 * 1e3:9.3f} ms")
    for label, t in rows:
        print(f"   {label:34s} {t * 1e3:9.4f} ms   {t_rk4 / t:8.0f}x faster than the baseline")
    print(f"   target (railway, compiled)         {PROPAGATE_TARGET * 1e3:9.4f} ms")
    vessel = load_predictor(ROOT / "generated" / "vessel.py")
    v_lo = np.array([0.0, 0.0, 0.3, 1.0, -0.2, -0.05])
    v_hi = np.array([2.0, 1.0, 0.5, 1.2, 0.2, 0.05])
    v_args = (np.array([50.0, -1.0]), np.array([60.0, 1.0]), VESSEL_THETA, VESSEL_THETA)
    t_v = per_call(repeat, 500, lambda: vessel.propagate(0.0, 1.0, v_lo, v_hi, *v_args))
    path = "compiled" if vessel.compiled else "Python"
    print(f"   vessel, {path:26s} {t_v * 1e3:9.4f} ms")
    reading = (-0.01, 0.02)  # an acceleration interval (m/s^2)
    t_dn = per_call(
        repeat,
        500,
        lambda: python.derived("acceleration", x_lo, x_hi, *args[:4], *reading, args[4]),
    )
    print("   derived, railway slope from an acceleration, one unbatched call")
    print(f"   numpy kernels (baseline)           {t_dn * 1e3:9.4f} ms")
    if compiled.compiled:
        t_dc = per_call(
            repeat,
            2000,
            lambda: compiled.derived("acceleration", x_lo, x_hi, *args[:4], *reading, args[4]),
        )
        print(
            f"   compiled (one C call)              {t_dc * 1e3:9.4f} ms"
            f"   {t_dn / t_dc:8.0f}x faster than the baseline"
        )


def tightness(repeat: int) -> None:
    from cdci_gen import load_predictor
    from cdci_gen.runtime.interval_ops import NumpyOps

    n = 10_000
    rng = np.random.default_rng(2)
    vessel = load_predictor(ROOT / "generated" / "vessel.py")
    centre = np.column_stack(
        [
            np.zeros(n),
            np.zeros(n),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-1, 2, n),
            rng.uniform(-0.5, 0.5, n),
            rng.uniform(-0.1, 0.1, n),
        ]
    )
    half = np.column_stack(
        [
            np.ones(n),
            np.ones(n),
            rng.uniform(0.0, 1.0, n),
            rng.uniform(0.0, 1.0, n),
            rng.uniform(0.0, 0.5, n),
            rng.uniform(0.0, 0.05, n),
        ]
    )
    x_lo, x_hi = centre - half, centre + half
    tau = (np.array([50.0, -1.0]), np.array([60.0, 1.0]))
    iv = NumpyOps()
    psi, u, v = (x_lo[:, 2], x_hi[:, 2]), (x_lo[:, 3], x_hi[:, 3]), (x_lo[:, 4], x_hi[:, 4])

    def exact():
        dlo, dhi = vessel.bounds_rhs(x_lo, x_hi, *tau, VESSEL_THETA, VESSEL_THETA)
        return dhi[:, 0] - dlo[:, 0], dhi[:, 1] - dlo[:, 1]

    def split():
        # the paper's Remark 4.1: each product bounded exactly on its own
        cos, sin = iv.cos(*psi), iv.sin(*psi)
        ucos, vsin = iv.mul(*u, *cos), iv.mul(*v, *sin)
        usin, vcos = iv.mul(*u, *sin), iv.mul(*v, *cos)
        x_rate = (ucos[1] - vsin[0]) - (ucos[0] - vsin[1])
        y_rate = (usin[1] + vcos[1]) - (usin[0] + vcos[0])
        return x_rate, y_rate

    def natural():
        # interval arithmetic on the expression as written
        cos, sin = iv.cos(*psi), iv.sin(*psi)
        x_rate = iv.sub(*iv.mul(*u, *cos), *iv.mul(*v, *sin))
        y_rate = iv.add(*iv.mul(*u, *sin), *iv.mul(*v, *cos))
        return x_rate[1] - x_rate[0], y_rate[1] - y_rate[0]

    print(f"4. vessel tightness: mean width of the x and y bound rates over {n} random boxes")
    print("   (psi half-width up to 1 rad, u and v straddling zero on many boxes)")
    print(f"   {'method':44s} {'x rate':>9s} {'y rate':>9s} {'time/call':>11s}")
    for label, job in (
        ("exact (generated analytic candidates)*", exact),
        ("paper's split max{u cos psi} - min{v sin psi}", split),
        ("plain interval arithmetic", natural),
    ):
        wx, wy = job()
        t = best(repeat, job)
        print(f"   {label:44s} {np.mean(wx):9.4f} {np.mean(wy):9.4f} {t * 1e3:9.2f} ms")
    print("   * time of the whole vessel bounds_rhs (all six states, both sides)")
    certified_row(vessel, x_lo, x_hi, tau)


#: Boxes of the tightness table given to the certified branch-and-bound (it is slow).
CERTIFIED_BOXES = 100


def certified_row(vessel, x_lo, x_hi, tau) -> None:
    """Row of the tightness table: the vessel generated without analytic candidates.

    Its x and y rates then come from the run-time certified branch-and-bound
    (``--methods monotone,extension,optimize,enclosure``); timed once, on the
    first ``CERTIFIED_BOXES`` boxes, against the exact method on the same boxes.
    """
    from cdci_gen import generate, load_predictor
    from cdci_gen.model import load_model_file

    methods = ("monotone", "extension", "optimize", "enclosure")
    model = load_model_file(ROOT / "models" / "vessel.py")["model"]
    lo, hi = x_lo[:CERTIFIED_BOXES], x_hi[:CERTIFIED_BOXES]
    with tempfile.TemporaryDirectory() as folder:
        optimized = load_predictor(generate(model, folder, methods=methods))
    rows = []
    for label, pred in (
        ("exact, on the same boxes*", vessel),
        ("certified branch-and-bound (--methods ...)*", optimized),
    ):
        start = time.perf_counter()
        dlo, dhi = pred.bounds_rhs(lo, hi, *tau, VESSEL_THETA, VESSEL_THETA)
        t = time.perf_counter() - start
        rows.append((label, dhi[:, 0] - dlo[:, 0], dhi[:, 1] - dlo[:, 1], t))
    print(f"   -- certified optimisation, first {CERTIFIED_BOXES} boxes, one batched call --")
    for label, wx, wy, t in rows:
        print(f"   {label:44s} {np.mean(wx):9.4f} {np.mean(wy):9.4f} {t * 1e3:9.2f} ms")
    excess = np.maximum(rows[1][1] - rows[0][1], rows[1][2] - rows[0][2])
    print(f"   certified minus exact width: mean {np.mean(excess):.2e}, max {np.max(excess):.2e}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--skip-generation", action="store_true")
    options = parser.parse_args()
    from cdci_gen import load_predictor
    from cdci_gen.runtime.tables import Table
    from cdci_gen.studies.railway.track import default_track

    if not options.skip_generation:
        generation()
    track = default_track()
    tables = {"r": Table(*track.table(), name="r")}
    railway = load_predictor(ROOT / "generated" / "railway.py")
    bounds_rhs(options.repeat, railway, tables, track.end)
    propagate(options.repeat, tables)
    tightness(options.repeat)


if __name__ == "__main__":
    main()
