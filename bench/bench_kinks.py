"""Issue 21: the default propagate's cost through kinks, per simulated second, with widths.

For each model (single_track, car, and for reference railway, vessel) the
representative box of bench/model_boxes.py, its standstill box (cars) and
``--boxes`` random boxes, each propagated over 1 s by the default mode:
accepted and rejected steps and rate evaluations per simulated second, on
the compiled path and (``--numpy``) on the numpy path, where the numpy
path runs ``runtime/integrate.py`` on the predictor's numpy rates (slow on
the cars: minutes). Boxes whose bounds diverge within the second are
skipped (named).

``--save FILE`` writes every box's result (lower and upper bounds at 1 s)
to a JSON file; ``--against FILE`` compares this run's results with a
saved one: per box the largest relative change of a component's width,
``|w - w_saved| / w_saved`` (the "same width to 1e-8 relative" of issue
21), and how far an end moved, over the saved width. Run once on the
baseline, save, change the integrator, run again against the file.

``--multistep`` also runs, on each box of a model without tables, scipy's
LSODA (Adams, BDF where it finds stiffness) and BDF on the same bound ODE
at the default mode's rtol and atol divided by sqrt(2 n) (so that their
weighted RMS norm bounds the default's max norm; no margin): the rates'
calls per simulated second, finite-difference Jacobians included, their
steps, and how far their ends are from the default propagate's result
over its width (a measure of what a multistep method would take, not a
result).

``--switches`` also counts, along the computed solution from the
representative box, the branch switches of the bounds: the sign changes
between consecutive accepted steps of ``a - b`` over every min and max
(``fmin``/``fmax``) the bounds take and of every condition they select
on (CasADi's ``if_else``), recorded as extra outputs of a CasADi Function
of the generated ``bounds``; a switch counts as real when the value is
above 1e-10 on both sides (below, ties flicker by rounding on every step).

Measured (seed 21, compiled; evaluations per simulated second, the
8th-order method alone, then recovered by 5(4) after rejections, issue 21):
single_track from its box 5798 -> 3248, from standstill 10195 -> 7043,
three random boxes 12314 -> 6044, 13814 -> 7106, 12326 -> 6188 (widths
within 1.1e-8 relative); the car from its box 734 -> 746, standstill 14551
-> 13681, four random boxes 6602 -> 4670, 2522 -> 1910, 1658 -> 1292, 4430
-> 2660 (up to 5.4e-8 wider); the vessel from its box 782 -> 404; the
railway (5(4) throughout) unchanged, 32 from its box. The numpy path takes
the same steps. ``--switches`` from single_track's box: 681 real switches
per s (630 distinct of 21 666 switching values) in 105 of 223 steps; the
car's 23 in 3 of 64; the vessel's 14 in 6 of 25.

Session 4 (seed 21, compiled, load ~3-10; the baseline, session 3's start,
afb5680 in a worktree of its own with its own venv, ``--save``, then this
tree ``--against`` it in the same session), recoveries of 6 steps doubled
after each failed probe of the 8th order (integrate.py, "Through kinks"):
single_track from its box 5798 -> 2672 (0.46), standstill 10195 -> 6791
(0.67), random boxes 12314 -> 5438, 13814 -> 6326, 12326 -> 5444
(0.44-0.46), widths 1.6e-8 to 1.9e-8 relative wider (the margin of the
extra accepted steps); the car 1058 -> 752 (0.71), standstill 13579 ->
13567 (1.00), random boxes 5810 -> 4604, 2870 -> 1922, 1814 -> 1244, 4418
-> 2756 (0.62-0.79), but afb5680's car predictor is another (its widths
33-48 % apart; on today's predictor against the 8th order alone: 1.02,
0.93, 0.62-0.76); the vessel 782 -> 368 (0.47).

Session 5 (seed 21, compiled, load ~3-13; afb5680 in /tmp/kinks-base with
its own venv running this script with ``--save``, then this tree
``--against`` it, in the same session; today's integrator unchanged):
single_track 5798 -> 2672 (0.46), standstill 10195 -> 6791 (0.67), random
boxes 0.44, 0.46, 0.44, widths 1.6e-8 to 1.9e-8 relative wider
(standstill 2.8e-9); the car 1058 -> 752 (0.71), standstill 13579 -> 13567
(1.00), random boxes 0.79, 0.67, 0.69, 0.62 (widths 33-48 % apart: another
predictor); the vessel 782 -> 368 (0.47), random boxes 0.80, 0.65, 0.81,
0.64. ``--multistep`` (LSODA / BDF calls per s, against afb5680's and
today's evaluations): the car's box 461 / 978 (1058, 752), standstill 3518
/ 5123 (13579, 13567), random boxes 2074, 1163, 779, 1754 by LSODA (0.36,
0.41, 0.43, 0.40 of afb5680's); single_track's box 2521 / 3289 (5798,
2672), standstill 4410 / 6719 (10195, 6791), random boxes 5220, 5341, 4523
by LSODA (0.42, 0.39, 0.37); the vessel's box 323 / 506 (782, 368), random
boxes 883, 705, 647, 507 by LSODA (0.58, 0.51, 0.53, 0.49); LSODA in 1.2 to
4.5 times today's steps, its ends 3e-10 to 3e-7 of the width from the
default's (8.7e-5 from the car's standstill, where the default crosses the
low-speed jump by jump steps). What did not pay, and why the car's steps
are short: ``integrate``'s "Through kinks".

Run: ``nice python bench/bench_kinks.py [--models a,b] [--boxes N] [--numpy]
[--save FILE | --against FILE] [--switches] [--multistep]``
"""

from __future__ import annotations

import argparse
import json
from collections import Counter

import numpy as np

from cdci_gen import load_predictor
from cdci_gen.builtin import predictor_file
from cdci_gen.errors import CdciError
from cdci_gen.runtime import integrate as rk

from model_boxes import CASES

MODELS = ("single_track", "car", "railway", "vessel")
SPAN = 1.0  # s
#: The default mode's tolerances (Predictor.propagate), for --multistep.
RTOL, ATOL = 1e-11, 1e-13
#: A branch switch is real when |a - b| is above this on both sides (--switches).
SWITCH_FLOOR = 1e-10
RANDOM_DRAW = 16


def boxes_of(name: str, count: int, seed: int) -> list[tuple[str, tuple[np.ndarray, ...]]]:
    """(label, box) pairs: the representative box, the standstill box, random boxes."""
    case = CASES[name]
    out = [("box", tuple(np.asarray(a, float).ravel() for a in case.box))]
    if case.standstill is not None:
        out.append(("standstill", tuple(np.asarray(a, float).ravel() for a in case.standstill)))
    if count:
        # drawn RANDOM_DRAW at a time, so that a box is the same whatever ``count``
        arrays = case.boxes(np.random.default_rng(seed), max(count, RANDOM_DRAW))
        for k in range(count):
            out.append((f"random {k}", tuple(np.ascontiguousarray(a[k], float) for a in arrays)))
    return out


def numpy_rhs(pred, tables, box):
    """The predictor's numpy rates y -> dy on the held inputs and parameters."""
    n = len(pred.states)
    prepared = pred._prepare_tables(tables)
    dom_lo, dom_hi = pred.state_domain
    u_lo, u_hi, th_lo, th_hi = box[2:]

    def rhs(y):
        e_lo = np.minimum(np.maximum(y[:n], dom_lo), dom_hi)
        e_hi = np.minimum(np.maximum(y[n:], dom_lo), dom_hi)
        dlo, dhi = pred._evaluate(prepared, [e_lo, e_hi, u_lo, u_hi, th_lo, th_hi])
        return np.concatenate([dlo, dhi])

    return rhs, prepared


def run_compiled(pred, tables, box):
    """(lo, hi, (accepted, rejected, evaluations)) of the compiled default propagate."""
    lo, hi = pred.propagate(0.0, SPAN, *box, tables)
    info, _ = pred._propagator().failure()
    return lo, hi, tuple(int(v) for v in info[:3])


def run_numpy(pred, tables, box):
    """(lo, hi, (accepted, rejected, evaluations)) of the numpy path's integrator."""
    rhs, prepared = numpy_rhs(pred, tables, box)
    n = len(pred.states)
    y, margin, stats = rk.integrate(
        rhs, 0.0, SPAN, np.concatenate(box[:2]), tableau=pred.tableau,
        crossing=pred._crossing(prepared), recovery=rk.recovery_for(pred.tableau),
    )
    lo, hi = rk.outward(y, margin, n)
    dom_lo, dom_hi = pred.state_domain
    lo, hi = np.clip(lo, dom_lo, dom_hi), np.clip(hi, dom_lo, dom_hi)
    return lo, hi, (stats.accepted, stats.rejected, stats.evaluations)


def switch_function(module):
    """A CasADi Function of the box -> (dlo, dhi, switching values) of ``bounds``."""
    import casadi as ca

    from cdci_gen.runtime import compiled as cpath
    from cdci_gen.runtime.interval_ops import CasadiOps

    values = []
    fmin, fmax, if_else = ca.fmin, ca.fmax, ca.if_else

    def rec_fmin(a, b):
        values.append(ca.SX(a) - ca.SX(b))
        return fmin(a, b)

    def rec_fmax(a, b):
        values.append(ca.SX(a) - ca.SX(b))
        return fmax(a, b)

    def rec_if_else(c, a, b, *rest):
        values.append(ca.SX(c) - 0.5)
        return if_else(c, a, b, *rest)

    ca.fmin, ca.fmax, ca.if_else = rec_fmin, rec_fmax, rec_if_else
    try:
        iv = CasadiOps(short_circuit=False)
        sym, tab_sx, tab = cpath._symbols(module)
        dlo, dhi = module.bounds(iv, *(cpath._parts(sym[k]) for k in cpath._BOX), tab)
    finally:
        ca.fmin, ca.fmax, ca.if_else = fmin, fmax, if_else
    ins = [sym[k] for k in cpath._BOX] + [tab_sx]
    outs = [ca.vertcat(*[ca.SX(d) for d in dlo]), ca.vertcat(*[ca.SX(d) for d in dhi]),
            ca.vertcat(*values)]
    return ca.Function("cdci_switches", ins, outs, {"cse": True})


def count_switches(pred, tables, box) -> str:
    """Branch switches of the bounds along the computed solution from ``box``."""
    fn = switch_function(pred._module)
    n = len(pred.states)
    prepared = pred._prepare_tables(tables)
    dom_lo, dom_hi = pred.state_domain
    u_lo, u_hi, th_lo, th_hi = box[2:]

    def evaluate(y):
        e_lo = np.minimum(np.maximum(y[:n], dom_lo), dom_hi)
        e_hi = np.minimum(np.maximum(y[n:], dom_lo), dom_hi)
        tab = []
        for table, (kind, index) in zip(prepared, pred._table_args, strict=True):
            lo, hi = (e_lo, e_hi) if kind == "state" else (u_lo, u_hi)
            tab.extend(float(v) for v in table.query_enclosed(lo[index], hi[index]))
        out = fn(e_lo, e_hi, u_lo, u_hi, th_lo, th_hi, np.array(tab))
        rates = np.concatenate([np.asarray(out[0]).ravel(), np.asarray(out[1]).ravel()])
        return rates, np.asarray(out[2]).ravel()

    ends = []
    norm_of = rk.error_norm

    def error_norm(err, y, y_new, rtol, atol):
        norm = norm_of(err, y, y_new, rtol, atol)
        if norm <= 1.0:
            ends.append((y.copy(), y_new.copy()))
        return norm

    rk.error_norm = error_norm
    try:
        rk.integrate(lambda y: evaluate(y)[0], 0.0, SPAN, np.concatenate(box[:2]),
                     tableau=pred.tableau, crossing=pred._crossing(prepared),
                     recovery=rk.recovery_for(pred.tableau))
    finally:
        rk.error_norm = norm_of
    flicker = real = switching_steps = 0
    which = Counter()
    for a, b in ends:
        va, vb = evaluate(a)[1], evaluate(b)[1]
        changed = np.sign(va) != np.sign(vb)
        strong = changed & (np.abs(va) > SWITCH_FLOOR) & (np.abs(vb) > SWITCH_FLOOR)
        flicker += int(np.count_nonzero(changed & ~strong))
        real += int(np.count_nonzero(strong))
        switching_steps += bool(strong.any())
        which.update(np.flatnonzero(strong).tolist())
    return (f"{fn.numel_out(2)} switching values; over {len(ends)} accepted steps: "
            f"{real / SPAN:.0f} real switches per s ({len(which)} distinct) in "
            f"{switching_steps} steps, {flicker / SPAN:.0f} flickers per s (below "
            f"{SWITCH_FLOOR:g})")


def casadi_rhs(pred, box):
    """The bound rates y -> dy through the CasADi Function of the generated
    ``bounds`` (faster than the numpy rates on the cars), for a model without
    tables; a box where they are undefined raises ``BoundingError``."""
    from cdci_gen.errors import BoundingError
    from cdci_gen.runtime import compiled as cpath

    fn = cpath.bounds_function(pred._module)
    n = len(pred.states)
    dom_lo, dom_hi = pred.state_domain
    u_lo, u_hi, th_lo, th_hi = box[2:]
    calls = [0]

    def rhs(t, y):
        calls[0] += 1
        e_lo = np.minimum(np.maximum(y[:n], dom_lo), dom_hi)
        e_hi = np.minimum(np.maximum(y[n:], dom_lo), dom_hi)
        out = fn(e_lo, e_hi, u_lo, u_hi, th_lo, th_hi, np.zeros(0))
        if float(out[2]) != 0.0:
            raise BoundingError(f"the bounds are undefined at t = {t!r}")
        return np.concatenate([np.asarray(out[0]).ravel(), np.asarray(out[1]).ravel()])

    return rhs, calls


def run_multistep(pred, box, lo, hi) -> str:
    """scipy's variable-order multistep solvers on the same bound ODE (--multistep).

    LSODA (Adams, switching to BDF where it finds the problem stiff) and BDF
    at the default mode's rtol and atol divided by sqrt(2 n) (their weighted
    RMS norm of the 2 n ends below 1 then bounds the default mode's max norm
    below 1), from the same box over SPAN: every
    call of the rates per simulated second (the finite-difference Jacobians'
    included), the steps, and how far their ends are from the default
    propagate's result (lo, hi) over its width (which includes its margin).
    They carry no margin: a measure of the evaluations a multistep method
    needs, not a candidate result.
    """
    from scipy.integrate import solve_ivp

    n = len(pred.states)
    tighter = np.sqrt(2 * n)
    parts = []
    for method in ("LSODA", "BDF"):
        rhs, calls = casadi_rhs(pred, box)
        try:
            sol = solve_ivp(rhs, (0.0, SPAN), np.concatenate(box[:2]), method=method,
                            rtol=RTOL / tighter, atol=ATOL / tighter)
        except CdciError as err:
            parts.append(f"{method} failed ({type(err).__name__})")
            continue
        if sol.status != 0:
            parts.append(f"{method} failed ({sol.message})")
            continue
        end = sol.y[:, -1]
        width = hi - lo
        with np.errstate(divide="ignore", invalid="ignore"):
            off = np.nanmax(np.maximum(np.abs(end[:n] - lo), np.abs(end[n:] - hi)) / width)
        parts.append(f"{method} {calls[0] / SPAN:.0f} evals/s, {sol.t.size - 1} steps, "
                     f"ends {off:.1e} of the width from the default's")
    return "; ".join(parts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", default=",".join(MODELS))
    parser.add_argument("--boxes", type=int, default=4, help="random boxes per model")
    parser.add_argument("--seed", type=int, default=21)
    parser.add_argument("--numpy", action="store_true", help="the numpy path too (slow)")
    parser.add_argument("--save", help="write the results to this JSON file")
    parser.add_argument("--against", help="compare the widths with this saved JSON file")
    parser.add_argument("--multistep", action="store_true",
                        help="scipy's LSODA and BDF on the same bound ODE (no tables)")
    parser.add_argument("--switches", action="store_true",
                        help="count the bounds' branch switches from the representative box")
    args = parser.parse_args()
    saved = json.loads(open(args.against).read()) if args.against else {}
    results: dict[str, list] = {}
    paths = ("compiled", "numpy") if args.numpy else ("compiled",)
    print(f"{'model':13} {'box':11} {'path':9} {'accepted/s':>10} {'rejected/s':>10} "
          f"{'evals/s':>8} {'width chg':>10} {'end moved':>10}")
    for name in args.models.split(","):
        case = CASES[name]
        tables = case.tables() if case.tables else None
        preds = {"compiled": load_predictor(predictor_file(name)),
                 "numpy": load_predictor(predictor_file(name), compile=False)}
        for label, box in boxes_of(name, args.boxes, args.seed):
            for path in paths:
                key = f"{name}/{label}/{path}"
                run = run_compiled if path == "compiled" else run_numpy
                try:
                    lo, hi, (acc, rej, evals) = run(preds[path], tables, box)
                except CdciError as err:
                    print(f"{name:13} {label:11} {path:9} skipped ({type(err).__name__})")
                    continue
                results[key] = [lo.tolist(), hi.tolist()]
                change = moved = ""
                if key in saved:
                    s_lo, s_hi = (np.array(v) for v in saved[key])
                    width = s_hi - s_lo
                    with np.errstate(divide="ignore", invalid="ignore"):
                        rel = np.abs((hi - lo) - width) / width
                        shift = np.maximum(np.abs(lo - s_lo), np.abs(hi - s_hi)) / width
                    change = f"{np.nanmax(rel):10.1e}"
                    moved = f"{np.nanmax(shift):10.1e}"
                print(f"{name:13} {label:11} {path:9} {acc / SPAN:10.0f} {rej / SPAN:10.0f} "
                      f"{evals / SPAN:8.0f} {change:>10} {moved:>10}", flush=True)
                if args.multistep and path == "compiled" and not preds[path].tables:
                    print(f"  multistep: {run_multistep(preds[path], box, lo, hi)}", flush=True)
        if args.switches:
            box = boxes_of(name, 0, args.seed)[0][1]
            print(f"  {name} switches: {count_switches(preds['numpy'], tables, box)}",
                  flush=True)
    if args.save:
        with open(args.save, "w") as out:
            json.dump(results, out)


if __name__ == "__main__":
    main()
