"""Issue 21: propagate against tight references of the same bound ODE, per model.

For each model (railway, vessel, kinematic_bicycle, trailer_chain,
single_track) random boxes from bench/model_boxes.py, every third a point
box (every interval of the box at its centre), each propagated over a span
drawn log-uniformly in [0.01, 1] s. The references: scipy's ``solve_ivp``
on the same bound ODE (the rates on the box clipped to the domain, as
``propagate`` evaluates them; a CasADi Function of the generated bounds),
DOP853 and RK45 at rtol 1e-13, atol 1e-15. A *failure* is a result inside
the exact solution by more than the two references disagree: a lower bound
above DOP853's by more than |DOP853 - RK45| (an upper bound below it),
any component.

Modes, side by side in one run:

- ``before``: the default mode as it was before issue 21, emulated on the
  numpy path (the margin the sum of the local error *estimates*, no
  landing on table breakpoints, no outward rounding); its cost is not
  timed (the numpy path);
- ``default``: ``propagate`` today on the compiled path (local tolerances
  plus rounding, rounded outward, landing on breakpoints);
- ``validated``: ``propagate(..., validated=True)`` with its step in C
  (runtime/validated_tape.py; best of 3).

Columns: failures / boxes (point boxes among them), the widths as the
median and largest excess over the reference's (``(ref_lo - lo) + (hi -
ref_hi)`` over ``1 + |ref|``, the largest over components), the rate
evaluations per simulated second (median), the time per propagate as a
ratio to the compiled default (median over boxes; CPU seconds: the default's the best of
3 rounds' means of 20 calls, the validated mode's the best of 3 calls, one call where
that takes over 2 s), and the validated mode's accepted + rejected steps per simulated
second (medians).

Run: ``nice python bench/bench_validated.py [--boxes N] [--models a,b] [--seed S]
[--validated-models a,b]`` (the validated mode on every model by default).
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.integrate import solve_ivp

from cdci_gen import load_predictor
from cdci_gen.builtin import predictor_file
from cdci_gen.errors import CdciError
from cdci_gen.runtime import integrate as rk
from cdci_gen.runtime.compiled import bounds_function
from cdci_gen.runtime.validated import validated_propagate

from _common import per_call, process_cpu, timed
from model_boxes import CASES

MODELS = ("railway", "vessel", "kinematic_bicycle", "trailer_chain", "single_track")
#: boxes per model by default (single_track's references cost seconds a box)
BOXES = {"railway": 30, "vessel": 30, "kinematic_bicycle": 24, "trailer_chain": 18,
         "single_track": 9}
REF_RTOL, REF_ATOL = 1e-13, 1e-15


def reference_rhs(pred, tables, box):
    """The bound ODE's rhs (t, y) -> dy of ``pred`` on the held inputs and parameters."""
    module = pred._module
    fn = bounds_function(module, short_circuit=False)
    n = len(pred.states)
    dom_lo, dom_hi = pred.state_domain
    prepared = pred._prepare_tables(tables)
    args = pred._table_args
    u_lo, u_hi, th_lo, th_hi = box[2:]

    def rhs(_t, y):
        e_lo = np.minimum(np.maximum(y[:n], dom_lo), dom_hi)
        e_hi = np.minimum(np.maximum(y[n:], dom_lo), dom_hi)
        # a point box's reference ends cross by an ulp of rounding: their hull
        e_lo, e_hi = np.minimum(e_lo, e_hi), np.maximum(e_lo, e_hi)
        tab = []
        for table, (kind, index) in zip(prepared, args, strict=True):
            lo, hi = (e_lo, e_hi) if kind == "state" else (u_lo, u_hi)
            tab.extend(float(v) for v in table.query_enclosed(lo[index], hi[index]))
        out = fn(e_lo, e_hi, u_lo, u_hi, th_lo, th_hi, np.array(tab))
        return np.concatenate([np.asarray(out[0]).ravel(), np.asarray(out[1]).ravel()])

    return rhs


def references(rhs, span, y0):
    ends = []
    for method in ("DOP853", "RK45"):
        sol = solve_ivp(rhs, (0.0, span), y0, method=method, rtol=REF_RTOL, atol=REF_ATOL)
        if not sol.success:
            return None
        ends.append(sol.y[:, -1])
    return ends


def before(pred_py, span, box, tables):
    """The pre-issue-21 default: margin = sum of local error estimates, no landing, no
    outward rounding (runtime/integrate.py's loop with its old step margin)."""
    n = len(pred_py.states)
    prepared = pred_py._prepare_tables(tables)
    dom_lo, dom_hi = pred_py.state_domain
    u_lo, u_hi, th_lo, th_hi = box[2:]

    def rhs(y):
        e_lo = np.minimum(np.maximum(y[:n], dom_lo), dom_hi)
        e_hi = np.minimum(np.maximum(y[n:], dom_lo), dom_hi)
        dlo, dhi = pred_py._evaluate(prepared, [e_lo, e_hi, u_lo, u_hi, th_lo, th_hi])
        return np.concatenate([dlo, dhi])

    saved = rk.step_margin
    rk.step_margin = lambda tableau, h, k, *_: rk.local_error(tableau, h, k)
    try:
        y, margin, stats = rk.integrate(
            rhs, 0.0, span, np.concatenate(box[:2]), tableau=pred_py.tableau
        )
    finally:
        rk.step_margin = saved
    lo = np.minimum(np.maximum(y[:n] - margin[:n], dom_lo), dom_hi)
    hi = np.minimum(np.maximum(y[n:] + margin[n:], dom_lo), dom_hi)
    return np.concatenate([lo, hi]), stats.evaluations


def cpu_per_call(fn, calls=20, repeat=3):
    """CPU seconds per call of ``fn``: the best of ``repeat`` rounds' means of ``calls``
    calls (CPU, not wall: the machine is shared, and a 50-us call is mostly noise on a
    wall clock)."""
    return per_call(fn, calls, repeat, cpu=process_cpu)


def best_timing(fn, repeat=3, long=2.0):
    """``fn()``'s result and its best CPU seconds of ``repeat`` calls, of one call where
    that takes over ``long`` seconds (the noise of a shared machine is then immaterial)."""
    first = timed(fn, cpu=process_cpu)
    if first.best_cpu > long:
        return first.result, first.best_cpu
    rest = timed(fn, repeat - 1, cpu=process_cpu)
    return rest.result, min(first.best_cpu, rest.best_cpu)


def draw(case, rng, count):
    """``count`` boxes (tuples of six (k,) arrays), every third a point box; spans (s)."""
    arrays = case.boxes(rng, count)
    out = []
    for k in range(count):
        box = [np.ascontiguousarray(a[k], dtype=float) for a in arrays]
        if k % 3 == 2:
            for j in (0, 2, 4):
                mid = 0.5 * (box[j] + box[j + 1])
                box[j], box[j + 1] = mid, mid.copy()
        out.append(tuple(box))
    spans = np.exp(rng.uniform(np.log(0.01), np.log(1.0), count))
    return out, spans


def excess(res, ref, n):
    scale = 1.0 + np.abs(ref)
    grow = np.concatenate([ref[:n] - res[:n], res[n:] - ref[n:]]) / scale
    return float(np.max(grow))


def run_model(name, count, rng, modes, validated_models):
    case = CASES[name]
    tables = case.tables() if case.tables else None
    pred_c = load_predictor(predictor_file(name))
    pred_py = load_predictor(predictor_file(name), compile=False)
    n = len(pred_c.states)
    boxes, spans = draw(case, rng, count)
    rows = {m: {"fail": 0, "fail_points": 0, "excess": [], "evals": [], "cost": [], "steps": []}
            for m in modes}
    used = points = 0
    for k, (box, span) in enumerate(zip(boxes, spans, strict=True)):
        rhs = reference_rhs(pred_py, tables, box)
        try:
            refs = references(rhs, span, np.concatenate(box[:2]))
            results = {}
            lo, hi = pred_c.propagate(0.0, span, *box, tables)
            t_default = cpu_per_call(lambda b=box, s=span: pred_c.propagate(0.0, s, *b, tables))
            info, _ = pred_c._propagator().failure()
            results["default"] = (np.concatenate([lo, hi]), info[2] / span, 1.0, None)
            if "before" in modes:
                y, evals = before(pred_py, span, box, tables)
                results["before"] = (y, evals / span, np.nan, None)
            if "validated" in modes and name in validated_models:
                args = (pred_c._module, 0.0, span, box, pred_c._prepare_tables(tables),
                        pred_c._table_args, pred_c.state_domain)
                # the tape recorded, the library built and the stepper made: a short span
                validated_propagate(*args[:2], min(span, 1e-3), *args[3:], compiled=True)
                (lo, hi, stats), t_val = best_timing(
                    lambda a=args: validated_propagate(*a, compiled=True))
                results["validated"] = (
                    np.concatenate([lo, hi]), stats.evaluations / span, t_val / t_default,
                    (stats.accepted / span, stats.rejected / span),
                )
        except CdciError as err:  # a box whose bounds diverge: no claim either way
            print(f"  {name} box {k}: skipped ({type(err).__name__}: {err})", flush=True)
            continue
        if refs is None:
            print(f"  {name} box {k}: a reference failed, skipped", flush=True)
            continue
        used += 1
        is_point = k % 3 == 2
        points += is_point
        # the true trajectories stay in the domain, to which propagate clips its result:
        # the references clipped likewise (a speed bound reaching below 0 is no failure)
        dom_lo, dom_hi = (np.tile(d, 2) for d in pred_c.state_domain)
        r1, r2 = (np.minimum(np.maximum(r, dom_lo), dom_hi) for r in refs)
        disagree = np.abs(r1 - r2)
        for mode, (y, evals, cost, steps) in results.items():
            inside = np.concatenate([y[:n] - r1[:n], r1[n:] - y[n:]])
            failed = bool(np.any(inside > disagree))
            row = rows[mode]
            row["fail"] += failed
            row["fail_points"] += failed and is_point
            row["excess"].append(excess(y, r1, n))
            row["evals"].append(evals)
            row["cost"].append(cost)
            if steps is not None:
                row["steps"].append(steps)
    return used, points, rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--boxes", type=int, default=None, help="boxes per model")
    parser.add_argument("--models", default=",".join(MODELS))
    parser.add_argument("--seed", type=int, default=21)
    parser.add_argument("--modes", default="before,default,validated")
    parser.add_argument("--validated-models", default=",".join(MODELS),
                        help="models the validated mode runs on")
    args = parser.parse_args()
    modes = args.modes.split(",")
    rng = np.random.default_rng(args.seed)
    print(f"{'model':18} {'mode':10} {'failures':>14} {'excess med':>11} {'excess max':>11} "
          f"{'evals/s':>9} {'cost':>8} {'steps/s':>15}")
    for name in args.models.split(","):
        used, points, rows = run_model(
            name, args.boxes or BOXES[name], rng, modes, args.validated_models.split(",")
        )
        for mode in modes:
            row = rows[mode]
            if not row["excess"]:
                continue
            fails = f"{row['fail']}/{used} ({row['fail_points']}/{points} pt)"
            cost = np.nanmedian(row["cost"]) if np.isfinite(row["cost"]).any() else np.nan
            steps = ""
            if row["steps"]:
                accepted, rejected = np.median(np.array(row["steps"]), axis=0)
                steps = f"{accepted:7.0f}+{rejected:<7.0f}"
            print(f"{name:18} {mode:10} {fails:>14} {np.median(row['excess']):11.2e} "
                  f"{np.max(row['excess']):11.2e} {np.median(row['evals']):9.0f} "
                  f"{cost:7.1f}x {steps:>15}", flush=True)


if __name__ == "__main__":
    main()
