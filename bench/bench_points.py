"""Issue 21: the default propagate against true trajectories from random point boxes.

Per model, ``--points`` random point boxes (every interval a point: the
state, inputs and parameters of one trajectory), the samplers of
tests/test_propagate.py, each propagated over ``--horizon`` s by the default
mode on the compiled path; the truth is ``solve_ivp`` DOP853 at rtol 1e-13,
atol 1e-15 of the model's own rates (sympy, lambdified). The railway runs
on a track with a breakpoint every 5 m (tests/test_propagate.py's KINKY
track: 1-40 m/s cross 0-8 kinks a second); its truth is integrated from kink
to kink, each segment with its own linear r (a terminal event where p
leaves it), so that no step of the reference straddles a kink. A *miss* is
a true end outside the result; "closest" is the least of ``min(truth - lo,
hi - truth) / (1 + |truth|)`` over components and points (negative: a miss);
"used" the largest of ``|truth - mid| / half`` (mid and half the midpoint
and half-width of a component's result), the share of the result's
half-width, which from a point box is the margin and the ends' drift apart
by the bounds' roundings, that the truth is off the midpoint (above 1: a
miss): how much room the default mode's margin, a sum of per-step
tolerances, leaves (issue 21).

Measured (seed 5, 1 s, this machine): 0 misses in 2500 railway points
(closest 6.8e-13 inside, seed 2), 300 each of the vessel, the kinematic
bicycle and the trailer chain (closest 5.8e-13, 4.5e-13, 6.9e-13) and 100 of
the single-track car (6.0e-12).

Session 5 (seed 5, 100 points each, 1 s; the railway 500 points, seed 2):
0 misses; "used" 2.0e-2 on the single-track car, 9.1e-2 on the vessel,
3.5e-3 on the kinematic bicycle, 3.5e-2 on the trailer chain, 4.1e-2 on the
railway; 1000 points each, seed 6: 0 misses, "used" 1.3e-1 on the
vessel, 3.8e-2 on the single-track car, 1.5e-2 on the bicycle, 7.8e-2 on
the trailer chain. The truth takes at most 0.13 of the half-width, which
from a point box is nearly all margin: on the vessel's worst point of
seed 5 (its first, v) it is 5.8e-13 off the midpoint, the margin 6.4e-12 (9 accepted steps), the
ends' drift 2e-15; a margin under a tenth of today's sum would have missed
there, one step's tolerance (a ninth of it) would have held by 20 %. The
single-track car's worst of seed 5 (point 86, vy): 7.9e-12 off, margin 4.0e-10 over
67 steps.

Run: ``nice python bench/bench_points.py [--models a,b] [--points N]
[--horizon S] [--seed S]``
"""

from __future__ import annotations

import argparse

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

from cdci_gen import load_predictor
from cdci_gen.builtin import model_file, predictor_file
from cdci_gen.errors import CdciError
from cdci_gen.model import load_model_file

MODELS = ("railway", "vessel", "kinematic_bicycle", "trailer_chain", "single_track")
TRUTH_RTOL, TRUTH_ATOL = 1e-13, 1e-15
RAILWAY_THETA = np.array([816.0, 4.82, 0.23508, 0.013608, 10.0])
TRACK_X = np.arange(-200.0, 400.0, 5.0)
TRACK_R = np.random.default_rng(7).uniform(-2e-3, 2e-3, TRACK_X.size)


def _vessel(rng):
    x = [0.0, 0.0, rng.uniform(-np.pi, np.pi), rng.uniform(-1, 2), rng.uniform(-0.5, 0.5),
         rng.uniform(-0.1, 0.1)]
    return x, [rng.uniform(0.0, 1.0), rng.uniform(-0.3, 0.3)], [25.8, 33.8, 2.76, 0.72, 0.86,
                                                                 1.90]


def _bicycle(rng):
    x = [0.0, 0.0, rng.uniform(-np.pi, np.pi), rng.uniform(1.0, 30.0)]
    return x, [rng.uniform(-0.3, 0.3), rng.uniform(-3.0, 3.0)], [1.156, 1.422]


def _chain(rng):
    return list(rng.uniform(-0.6, 0.6, 4)), [rng.uniform(-5, 10), rng.uniform(-0.5, 0.5)], [
        2.8, 4.0, 4.0, 4.0]


def _car(rng):
    x = [0.0, 0.0, rng.uniform(-np.pi, np.pi), rng.uniform(3.0, 30.0), rng.uniform(-1.0, 1.0),
         rng.uniform(-0.5, 0.5), rng.uniform(-0.1, 0.1)]
    u = [rng.uniform(-0.2, 0.2), rng.uniform(-2000.0, 3000.0)]
    return x, u, [1225.9, 1538.9, 0.883, 1.508, 1.0, 10.0, 1.3]


def _railway(rng):
    x = [rng.uniform(-50, 50), rng.uniform(1, 40), rng.uniform(-0.02, 0.02)]
    return x, [rng.uniform(100, 400)], list(RAILWAY_THETA * (1 + rng.uniform(-0.05, 0.05)))


SAMPLERS = {"railway": _railway, "vessel": _vessel, "kinematic_bicycle": _bicycle,
            "trailer_chain": _chain, "single_track": _car}


def model_truth(name):
    """truth(x0, u, theta, horizon) -> the true state at the horizon, or None."""
    model = load_model_file(model_file(name))["model"]
    rates = [sp.lambdify(model.symbols, f, "numpy") for f in model.rhs]

    def truth(x0, u, theta, horizon):
        def rhs(_t, s):
            return [rate(*s, *u, *theta) for rate in rates]

        sol = solve_ivp(rhs, (0.0, horizon), np.array(x0, float), method="DOP853",
                        rtol=TRUTH_RTOL, atol=TRUTH_ATOL)
        return sol.y[:, -1] if sol.success else None

    return truth


def railway_truth(x0, u, theta, horizon):
    """From kink to kink (the module docstring); None if the train stops."""
    (fj,), (m, a, b, c, g) = u, theta
    t, x = 0.0, np.array(x0, dtype=float)
    k = int(np.searchsorted(TRACK_X, x[0], side="right")) - 1
    while t < horizon:
        x_a, x_b = float(TRACK_X[k]), float(TRACK_X[k + 1])
        slope = (TRACK_R[k + 1] - TRACK_R[k]) / (x_b - x_a)

        def f(_t, s, r0=float(TRACK_R[k]), x_a=x_a, slope=slope):
            p, v, alpha = s
            r = r0 + slope * (p - x_a)
            return [v, (fj - a - b * v - c * v**2) / m - g * np.sin(alpha), r * v]

        def ahead(_t, s, x_b=x_b):
            return s[0] - x_b

        def behind(_t, s, x_a=x_a):
            return s[0] - x_a

        ahead.terminal, ahead.direction = True, 1
        behind.terminal, behind.direction = True, -1
        part = solve_ivp(f, (t, horizon), x, method="DOP853", rtol=TRUTH_RTOL, atol=TRUTH_ATOL,
                         events=(ahead, behind))
        if part.y[1].min() < 0.0:
            return None
        t, x = part.t[-1], part.y[:, -1]
        if part.status == 1:
            k += 1 if part.t_events[0].size else -1
    return x


def run_model(name, points, horizon, rng):
    pred = load_predictor(predictor_file(name))
    truth = railway_truth if name == "railway" else model_truth(name)
    tables = {"r": (TRACK_X, TRACK_R)} if name == "railway" else None
    used = misses = 0
    closest, share = np.inf, 0.0
    for k in range(points):
        x0, u, theta = SAMPLERS[name](rng)
        point = [np.array(v, dtype=float) for v in (x0, x0, u, u, theta, theta)]
        end = truth(x0, u, theta, horizon)
        if end is None:
            continue
        try:
            lo, hi = pred.propagate(0.0, horizon, *point, tables)
        except CdciError as err:
            print(f"  {name} point {k}: skipped ({type(err).__name__})")
            continue
        used += 1
        inside = float(np.min(np.minimum(end - lo, hi - end) / (1.0 + np.abs(end))))
        closest = min(closest, inside)
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        with np.errstate(divide="ignore", invalid="ignore"):
            share = max(share, float(np.max(np.abs(end - mid) / half)))
        if inside < 0.0:
            misses += 1
            print(f"  {name} point {k} missed: x0 {x0}, u {u}, theta {theta}", flush=True)
    return used, misses, closest, share


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", default=",".join(MODELS))
    parser.add_argument("--points", type=int, default=100)
    parser.add_argument("--horizon", type=float, default=1.0, help="s")
    parser.add_argument("--seed", type=int, default=5)
    args = parser.parse_args()
    print(f"{'model':18} {'points':>7} {'misses':>7} {'closest':>10} {'used':>9}")
    for name in args.models.split(","):
        used, misses, closest, share = run_model(
            name, args.points, args.horizon, np.random.default_rng(args.seed)
        )
        print(f"{name:18} {used:7d} {misses:7d} {closest:10.1e} {share:9.1e}", flush=True)


if __name__ == "__main__":
    main()
