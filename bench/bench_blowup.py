"""Benchmark: why the multi-body car's propagated bounds blow up (models/multibody_car.py).

Prints, from the representative box of bench/model_boxes.py (driving at
10-10.1 m/s):

1. the widths of the wheel spins, slips and planar velocities after
   0-100 ms (compiled ``propagate``, the Python path where there is no
   compiler);
2. the width Jacobian of the generated bound dynamics on the box reached
   at 20 ms, W[i, j] = d(dhi_i - dlo_i)/d(width_j) (central differences of
   ``bounds_rhs``, each state widened on both sides), its leading
   eigenvalue and mode;
3. the same for exact Müller bounds to first order: the Metzler majorant
   of the model's true Jacobian at the box centre (off-diagonal entries in
   absolute value; central differences of the lambdified rates), and per
   wheel the spin / slip pair: its true eigenvalues a +- bi, its majorant's
   dominant eigenvalue and the least any constant coordinates of the pair
   allow, a + |b|.

The leading eigenvalue of W against that of the majorant says how much of
the growth the enclosures add; the rest is Müller's theorem on this model.

Run: ``python bench/bench_blowup.py`` (about a minute of CPU with the C
library cached; the load average is printed).
"""

from __future__ import annotations

import os

import numpy as np
import sympy as sp

from _common import children_cpu, process_cpu
from model_boxes import CASES

TIMES = (0.005, 0.01, 0.02, 0.03, 0.05, 0.07, 0.1)
SHOWN = ("om_fl", "om_rl", "ka_fl", "ka_rl", "vx", "vy", "r")
JACOBIAN_AT = 0.02


def widths(pred, box) -> dict[float, tuple[np.ndarray, np.ndarray]]:
    """The propagated box at each of ``TIMES`` (until a failure)."""
    x_lo, x_hi, u_lo, u_hi, th_lo, th_hi = box
    print(f"1. widths after t (propagate, {'compiled' if pred.compiled else 'Python path'})")
    print("   " + f"{'t (s)':>7s}" + "".join(f"{n:>10s}" for n in SHOWN))
    index = [pred.states.index(n) for n in SHOWN]
    row = x_hi - x_lo
    print("   " + f"{0.0:7.3f}" + "".join(f"{row[i]:10.3g}" for i in index))
    boxes, lo, hi, t0 = {}, x_lo, x_hi, 0.0
    for t1 in TIMES:
        lo, hi = pred.propagate(t0, t1, lo, hi, u_lo, u_hi, th_lo, th_hi)
        boxes[t1], t0 = (lo, hi), t1
        row = hi - lo
        print("   " + f"{t1:7.3f}" + "".join(f"{row[i]:10.3g}" for i in index))
    return boxes


def width_jacobian(pred, lo, hi, box) -> np.ndarray:
    """W[i, j] = d(dhi_i - dlo_i)/d(width_j), state j widened on both sides."""
    _, _, u_lo, u_hi, th_lo, th_hi = box

    def rate(a, b):
        dlo, dhi = pred.bounds_rhs(a, b, u_lo, u_hi, th_lo, th_hi)
        return dhi - dlo

    base = rate(lo, hi)
    n = lo.size
    jacobian = np.zeros((n, n))
    for j in range(n):
        eps = 1e-4 * max(hi[j] - lo[j], 1e-6)
        a, b = lo.copy(), hi.copy()
        a[j] -= eps
        b[j] += eps
        jacobian[:, j] = (rate(a, b) - base) / (2 * eps)
    return jacobian


def true_jacobian(model, centre: np.ndarray) -> np.ndarray:
    """The rates' Jacobian in the states at a point (central differences)."""
    rates = [sp.lambdify(model.symbols, f, "numpy") for f in model.rhs]
    n = len(model.states)
    jacobian = np.zeros((n, n))
    for j in range(n):
        h = 1e-6 * max(1.0, abs(centre[j]))
        a, b = centre.copy(), centre.copy()
        a[j] -= h
        b[j] += h
        jacobian[:, j] = [(float(f(*b)) - float(f(*a))) / (2 * h) for f in rates]
    return jacobian


def majorant(a: np.ndarray) -> np.ndarray:
    m = np.abs(a)
    np.fill_diagonal(m, np.diag(a))
    return m


def leading(a: np.ndarray) -> tuple[float, np.ndarray]:
    values, vectors = np.linalg.eig(a)
    k = int(np.argmax(values.real))
    mode = np.abs(vectors[:, k].real)
    return float(values[k].real), mode / mode.max()


def main() -> None:
    from cdci_gen import load_predictor
    from cdci_gen.builtin import model_file, predictor_file
    from cdci_gen.model.loading import load_model_file

    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    cpu = process_cpu()
    case = CASES["multibody_car"]
    pred = load_predictor(predictor_file("multibody_car"))
    boxes = widths(pred, case.box)
    lo, hi = boxes[JACOBIAN_AT]
    python = load_predictor(predictor_file("multibody_car"), compile=False)
    w = width_jacobian(python, lo, hi, case.box)
    rate, mode = leading(w)
    names = python.states
    top = ", ".join(f"{names[i]} {mode[i]:.2f}" for i in np.argsort(-mode)[:6])
    print(f"\n2. generated bound dynamics, box reached at {JACOBIAN_AT * 1e3:g} ms:")
    print(f"   width Jacobian's leading eigenvalue {rate:.1f} /s; mode: {top}")
    model = load_model_file(model_file("multibody_car"))["model"]
    _, _, u_lo, u_hi, th_lo, th_hi = case.box
    centre = np.concatenate([(lo + hi) / 2, (u_lo + u_hi) / 2, (th_lo + th_hi) / 2])
    j = true_jacobian(model, centre)
    exact, _ = leading(majorant(j))
    print("\n3. exact Müller bounds to first order (true Jacobian at the box centre):")
    print(f"   true Jacobian's spectral abscissa {np.linalg.eigvals(j).real.max():.1f} /s;")
    extra = rate - exact
    print(f"   its Metzler majorant's {exact:.1f} /s (enclosures and box width add {extra:.1f} /s)")
    for wheel in ("fl", "rl"):
        i, k = names.index(f"om_{wheel}"), names.index(f"ka_{wheel}")
        pair = j[np.ix_([i, k], [i, k])]
        a_b = np.linalg.eigvals(pair)
        a, b = float(a_b.real.max()), float(np.abs(a_b.imag).max())
        print(
            f"   wheel {wheel}: d(om)/d(ka) {pair[0, 1]:.4g}, d(ka)/d(om) {pair[1, 0]:.4g}, "
            f"d(ka)/d(ka) {pair[1, 1]:.4g}; eigenvalues {a:.1f} +- {b:.1f}i; "
            f"majorant {leading(majorant(pair))[0]:.1f} /s, any coordinates >= {a + b:.1f} /s; "
            f"W[om, ka] {w[i, k]:.4g}"
        )
    print(
        f"\nCPU {process_cpu() - cpu:.1f} s (+ {children_cpu():.1f} s "
        f"in child processes: a C build); load average at end: {os.getloadavg()[0]:.2f}"
    )


if __name__ == "__main__":
    main()
