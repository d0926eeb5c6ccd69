"""Benchmark: every built-in model's predictor, and the railway's and vessel's figures.

Prints, each beside a baseline measured in the same run:

1. for every built-in model (``cdci-gen models``; ``--models a,b`` for some),
   one table: today's generator ("after") beside the generator before
   issue 9 ("before": ``--methods monotone,extension,analytic,optimize,
   enclosure``, the method order without piecewise and centered):
   generation time (CPU and wall, in a child process stopped after
   ``--gen-timeout`` s: the before-generator does not return on the
   multi-body car); the C build in a fresh cache (CPU including the
   compilers', and wall); the bounds' instruction count and whether they run
   as straight-line C, as C in units (above ``runtime.compiled.UNITS_THRESHOLD``)
   or as an interpreted tape (above ``TAPE_THRESHOLD``); ``bounds_rhs`` (numpy path) on 10^5
   random boxes (bench/model_boxes.py; in calls of 25 000 boxes, scaled from
   fewer boxes where 10^5 would pass the budget, and said so); the C
   bounds' cost per evaluation (inside ``propagate``: there is no batched
   compiled ``bounds_rhs``); ``propagate`` per simulated second from the
   model's representative box, compiled and on the Python path, and from
   standstill for the car models (spans of 1 ms to 1 s tried in turn within
   ``--budget`` / ``--py-budget`` s of CPU; a run stopped by its budget
   prints "> X (stopped ...)"); face-range looseness median / p95 per bound
   (bench/looseness.py) with the sampled violations (must be 0); then a
   summary table;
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

Times are CPU seconds (wall times on a shared machine include waiting for a
core): the thread's (``time.thread_time``) for what runs in this process, plus
the children's (``getrusage``) for builds and generation; the load average is
printed at the start and the end.

Run: ``python bench/bench_predictor.py [--models a,b] [--quick] [--sections 1,2,3,4]``
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cdci_gen.errors import CdciError

from _common import (
    children_cpu,
    cpu_with_children,
    per_call,
    process_cpu,
    railway_log,
    thread_cpu,
    timed,
    wall,
)
from looseness import (
    LOOSENESS_TARGET,
    REFINED,
    SAMPLES,
    looseness,
    print_looseness,
    worst_p95,
)
from model_boxes import CASES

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
    return timed(job, repeat).best


# ---------------------------------------------------------------------------
# 1. the per-model table: every built-in model, today's generator beside the
#    generator before issue 9, measured in this run
# ---------------------------------------------------------------------------

#: The generator before issue 9: the method order without piecewise and centered.
BEFORE = ("monotone", "extension", "analytic", "optimize", "enclosure")
VARIANTS = {"after": None, "before": BEFORE}
#: Per-model looseness sampling (samples per face, L-BFGS-B refinements): the
#: multibody car's 29 rates of ~1500 operations are costly to sample and refine.
LOOSE_SAMPLING = {"multibody_car": (1000, 0)}
CHUNK = 25_000  # boxes per bounds_rhs call (bounded memory: 1300 arrays a call)
SPANS = (0.001, 0.01, 0.1, 1.0)  # simulated seconds tried in turn, within the budget


@dataclass
class Figures:
    """One variant's figures (strings ready to print, numbers for the summary)."""

    cells: dict[str, str] = field(default_factory=dict)
    numbers: dict[str, float] = field(default_factory=dict)
    looseness: dict | None = None
    violations: int | None = None
    python: object = None


def generate_child(name: str, methods: str, out: str) -> None:
    """(In a child process) generate a built-in model, print CPU and wall seconds as JSON."""
    from cdci_gen import generate
    from cdci_gen.builtin import model_file
    from cdci_gen.model.loading import load_model_file

    model = load_model_file(model_file(name))["model"]
    chosen = tuple(methods.split(",")) if methods else None
    timing = timed(lambda: generate(model, out, methods=chosen, model_path=f"models/{name}.py"))
    print(json.dumps({"cpu": timing.best_cpu, "wall": timing.best, "path": str(timing.result)}))


def generate_timed(name: str, methods, out: Path, timeout: float) -> tuple[Path | None, str, dict]:
    """Generate in a child process stopped after ``timeout`` s: (path or None, cell, numbers)."""
    command = [
        sys.executable,
        __file__,
        "--generate-child",
        name,
        "--child-methods",
        ",".join(methods or ()),
        "--child-out",
        str(out),
    ]
    start, children = wall(), children_cpu()
    child = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True, text=True
    )
    try:
        stdout, stderr = child.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(child.pid, signal.SIGKILL)
        child.communicate()
        seconds, cpu = wall() - start, children_cpu() - children
        return None, f"> {cpu:.0f} / > {seconds:.0f} (stopped)", {"gen_stopped": seconds}
    if child.returncode != 0:
        last = (stderr.strip().splitlines() or ["?"])[-1]
        return None, f"failed: {last[:60]}", {}
    result = json.loads(stdout.strip().splitlines()[-1])
    cell = f"{result['cpu']:.2f} / {result['wall']:.2f}"
    return Path(result["path"]), cell, {"gen_cpu": result["cpu"]}


def build_timed(path: Path, cache: Path) -> tuple[object, str, dict]:
    """Load and compile in a fresh cache: (predictor, cell, numbers)."""
    from cdci_gen import load_predictor

    os.environ["CDCI_GEN_CACHE"] = str(cache)
    pred = load_predictor(path)
    timing = timed(lambda: pred.compiled, cpu=cpu_with_children)
    if not timing.result:
        return pred, "not compilable (COMPILABLE = False)", {}
    cpu = timing.best_cpu
    return pred, f"{cpu:.1f} / {timing.best:.1f}", {"build_cpu": cpu}


def instructions(pred) -> str:
    """The bounds' instruction count and how they run (straight-line C or tape)."""
    from cdci_gen.runtime import compiled as cpath
    from cdci_gen.runtime import units
    from cdci_gen.runtime.tape import record_bounds

    recorded = record_bounds(pred._module)
    count = (
        recorded[0].shape[0]
        if recorded is not None
        else (cpath.bounds_function(pred._module).n_instructions())
    )
    if count > cpath.TAPE_THRESHOLD:
        how = "tape (interpreted)"
    elif count > cpath.UNITS_THRESHOLD:
        how = f"C in units of <= {units.UNIT_SIZE}"
    else:
        how = "straight-line C"
    return f"{count} ({how})"


def bounds_timed(pred, boxes_fn, n: int, tables, budget: float) -> tuple[str, float]:
    """CPU of the numpy ``bounds_rhs`` on n boxes (in calls of CHUNK boxes): batches of
    100, 1000, ... boxes in turn, scaled to n from the last one when the next would
    take more than ``budget`` s. Returns (cell, ms for n boxes)."""
    rng = np.random.default_rng(1)
    done, cpu = 0, 0.0
    while done < n:
        count = min(n, max(100, 10 * done))
        if done and cpu * count / done > budget:
            break
        boxes = boxes_fn(rng, count)
        def chunks(boxes=boxes, count=count):
            for a in range(0, count, CHUNK):
                pred.bounds_rhs(*(part[a : a + CHUNK] for part in boxes), tables)

        cpu, done = timed(chunks, cpu=thread_cpu).best_cpu, count
    if done == n:
        return f"{cpu * 1e3:.1f}", cpu * 1e3
    scaled = cpu * n / done
    return f"~{scaled * 1e3:.3g} (scaled from {done} boxes: {cpu:.1f} s)", scaled * 1e3


class _OutOfTime(Exception):  # noqa: N818 (a signal, not an error)
    pass


def _alarm(_signum, _frame):
    raise _OutOfTime


def _c_run(pred, t1: float, box, tables, max_steps: int):
    """One compiled propagate: (ok, code, CPU s, steps, evaluations, t at failure, widest)."""
    from cdci_gen.runtime import compiled as cpath

    propagator = pred._propagator()
    address = pred._c_tables_address(pred._prepare_tables(tables))
    timing = timed(lambda: propagator.run(0.0, t1, box, address, 1e-11, 1e-13, max_steps),
                   cpu=thread_cpu)
    (code, y), cpu = timing.result, timing.best_cpu
    info, _ = propagator.failure()
    n = y.size // 2
    widest = float(np.max(y[n:] - y[:n]))
    return code == cpath.CODE_OK, code, cpu, info[0] + info[1], info[2], info[3], widest


def propagate_compiled(pred, box, tables, budget: float) -> tuple[str, float | None, str]:
    """CPU per simulated second of the compiled ``propagate`` (spans grown within the
    budget, steps capped), with the widest interval at the end of the span:
    (cell, ms per simulated s, C microseconds per evaluation)."""
    from cdci_gen.runtime import compiled as cpath

    last, steps_cap, per_step, stop = None, 100_000, None, ""
    _c_run(pred, SPANS[0], box, tables, 100)  # warm-up: caches, tables
    for span in SPANS:
        if per_step is not None:
            steps_cap = max(100, int(budget / per_step))
        ok, code, cpu, steps, evals, t_fail, widest = _c_run(pred, span, box, tables, steps_cap)
        per_step = max(cpu, 1e-6) / max(steps, 1)
        if not ok:
            what = "its steps" if code == cpath.CODE_STEPS else f"code {code}"
            stop = (
                f"over {span:g} s stopped at t = {t_fail:.3g} ({what}, {int(steps)} steps, "
                f"{cpu:.0f} s)"
            )
            if last is None:
                return f"> {cpu / span * 1e3:.0f} ({stop})", None, f"{cpu / evals * 1e6:.1f}"
            break
        last = (span, cpu, evals, widest)
        if cpu * 10 > budget:
            break
    span, cpu, evals, widest = last
    if span == 1.0 and cpu < 0.05:  # fast: best of several runs
        cpu = min(_c_run(pred, span, box, tables, 100_000)[2] for _ in range(5))
    note = f"widest {widest:.3g}" if span == 1.0 else f"over {span:g} s: widest {widest:.3g}"
    if stop:
        note += f"; {stop}"
    return f"{cpu / span * 1e3:.3f} ({note})", cpu / span * 1e3, f"{cpu / evals * 1e6:.1f}"


def propagate_python(pred, box, tables, budget: float) -> tuple[str, float | None]:
    """CPU per simulated second of the Python path's ``propagate`` (spans grown
    within the budget, stopped by a CPU-time alarm)."""
    last = None
    pred.bounds_rhs(*box, tables)  # warm-up: the first call prepares tables and caches
    previous = signal.signal(signal.SIGPROF, _alarm)
    try:
        for span in SPANS:
            signal.setitimer(signal.ITIMER_PROF, budget)
            cpu = thread_cpu()
            try:
                pred.propagate(0.0, span, *box, tables)
            except _OutOfTime:
                cpu = thread_cpu() - cpu
                if last is None:
                    return f"> {cpu / span * 1e3:.0f} (stopped: {cpu:.0f} s CPU, {span:g} s)", None
                break
            except CdciError as err:
                return f"failed over {span:g} s: {type(err).__name__}: {str(err)[:50]}", None
            finally:
                signal.setitimer(signal.ITIMER_PROF, 0)
            last = (span, thread_cpu() - cpu)
            if last[1] * 10 > budget:
                break
    finally:
        signal.signal(signal.SIGPROF, previous)
    span, cpu = last
    note = "" if span == 1.0 else f" (over {span:g} s)"
    return f"{cpu / span * 1e3:.1f}{note}", cpu / span * 1e3


def measure(name: str, variant: str, methods, options, folder: Path) -> Figures:
    """Every figure but the looseness of one model generated one way."""
    from cdci_gen import load_predictor
    from cdci_gen.builtin import predictor_file

    case = CASES[name]
    figures = Figures()
    cells = figures.cells
    timeout = options.gen_timeout if variant == "after" else options.before_timeout
    path, cells["generation"], numbers = generate_timed(name, methods, folder / variant, timeout)
    figures.numbers.update(numbers)
    if path is None:
        return figures
    if variant == "after":
        same = path.read_bytes() == predictor_file(name).read_bytes()
        cells["generation"] += " (= committed)" if same else " (DIFFERS from committed)"
        if name in TARGETS:
            cells["generation"] += f" target {TARGETS[name]:g} s"
    pred, cells["build"], numbers = build_timed(path, folder / f"cache-{variant}")
    figures.numbers.update(numbers)
    compiled = "build_cpu" in numbers
    if compiled:
        cells["instructions"] = instructions(pred)
    tables = case.tables() if case.tables else None
    cells["bounds_rhs"], figures.numbers["bounds_ms"] = bounds_timed(
        pred, case.boxes, options.boxes, tables, options.budget
    )
    figures.python = load_predictor(path, compile=False)
    for label, box in (("", case.box), (" rest", case.standstill)):
        if box is None:
            continue
        if compiled:
            cell, ms, per_eval = propagate_compiled(pred, box, tables, options.budget)
            cells["prop C" + label] = cell
            if ms is not None:
                figures.numbers["prop_c" + label] = ms
            if label == "" and per_eval:
                cells["C eval"] = per_eval
        cell, _ = propagate_python(figures.python, box, tables, options.py_budget)
        cells["prop py" + label] = cell
    return figures


def looseness_of(name: str, figures: dict, options) -> None:
    """Looseness of every variant that generated, on the same boxes and face samples."""
    from cdci_gen.builtin import model_file
    from cdci_gen.model.loading import load_model_file

    case = CASES[name]
    preds = {v: f.python for v, f in figures.items() if f.python is not None}
    if not preds:
        return
    model = load_model_file(model_file(name))["model"]
    samples, refined = LOOSE_SAMPLING.get(name, (SAMPLES, REFINED))
    rng = np.random.default_rng(9)
    timing = timed(lambda: looseness(
        model,
        preds,
        case.boxes(rng, options.loose_boxes),
        rng,
        tables=case.tables() if case.tables else None,
        functions=case.functions() if case.functions else None,
        samples=samples,
        refined=refined,
    ), cpu=thread_cpu)
    (result, violations), cpu = timing.result, timing.best_cpu
    worst = worst_p95(result)
    for variant in preds:
        f = figures[variant]
        f.looseness, f.violations = result[variant], violations[variant]
        f.numbers["worst_p95"] = worst[variant]
        f.cells["looseness"] = f"worst p95 {worst[variant]:.3g}, violations {violations[variant]}"
    print_looseness(
        f"looseness per bound, {options.loose_boxes} boxes, {samples} + {samples} samples "
        f"and {refined} L-BFGS-B refinement(s) a face end ({cpu:.0f} s CPU)",
        result,
        violations,
        target=LOOSENESS_TARGET if name == "single_track" else None,
    )


ROWS = (
    ("generation", "generation CPU / wall (s)"),
    ("build", "C build, fresh cache: CPU incl. cc / wall (s)"),
    ("instructions", "bounds instructions (how they run)"),
    ("bounds_rhs", "bounds_rhs, numpy, {boxes} boxes: CPU (ms)"),
    ("C eval", "bounds in C, per evaluation (us, in propagate)"),
    ("prop C", "propagate, compiled: CPU ms per simulated s"),
    ("prop py", "propagate, Python path: CPU ms per simulated s"),
    ("prop C rest", "  from standstill, compiled"),
    ("prop py rest", "  from standstill, Python path"),
    ("looseness", "face-range looseness (table below)"),
)


def model_header(name: str) -> str:
    from cdci_gen.analysis.budget import ops
    from cdci_gen.builtin import model_file
    from cdci_gen.model.loading import load_model_file

    model = load_model_file(model_file(name))["model"]
    total = sum(ops(f) for f in model.rhs)
    return (
        f"{name}: {len(model.states)} states, {len(model.inputs)} inputs, "
        f"{len(model.parameters)} parameters, {total} operations in its rates"
    )


def per_model(options) -> dict:
    """Section 1: the per-model table, today's generator beside the one before issue 9."""
    results = {}
    width = 48
    print("1. every built-in model: today's generator ('after') beside the generator before")
    print(f"   issue 9 ('before': --methods {','.join(BEFORE)}), measured in this run;")
    print("   CPU seconds (this thread; builds add the compilers, generation its child); budgets:")
    print(
        f"   generation {options.gen_timeout:g} s wall ({options.before_timeout:g} s before), "
        f"a measurement {options.budget:g} s CPU (Python path {options.py_budget:g} s)"
    )
    with tempfile.TemporaryDirectory(prefix="bench-predictor-") as tmp:
        for name in options.models:
            print(f"\n   == {model_header(name)}")
            figures = {}
            for variant, methods in VARIANTS.items():
                figures[variant] = measure(name, variant, methods, options, Path(tmp) / name)
            results[name] = figures
            print(f"   {'':{width}s} {'after':44s} before")
            for key, label in ROWS:
                after = figures["after"].cells.get(key, "-")
                before = figures["before"].cells.get(key, "-")
                if after == "-" and before == "-":
                    continue
                label = label.format(boxes=f"{options.boxes:.0e}".replace("+0", ""))
                print(f"   {label:{width}s} {after:44s} {before}")
            sys.stdout.flush()
            looseness_of(name, figures, options)
            sys.stdout.flush()
    summary(results)
    return results


def summary(results: dict) -> None:
    print("\n   summary (CPU; after / before; '-' not measured, 'stop' stopped by its budget)")
    print(
        f"   {'model':18s} {'gen s':>11s} {'build s':>10s} {'bounds_rhs ms':>18s}"
        f" {'prop C ms/s':>15s} {'rest C ms/s':>15s} {'worst p95':>18s} {'viol.':>6s}"
    )

    def pair(name, key, fmt):
        out = []
        for variant in ("after", "before"):
            f = results[name][variant]
            value = f.numbers.get(key)
            if value is None:
                out.append("stop" if key == "gen_cpu" and "gen_stopped" in f.numbers else "-")
            else:
                out.append(format(value, fmt))
        return "/".join(out)

    for name in results:
        viol = "/".join(
            "-" if results[name][v].violations is None else str(results[name][v].violations)
            for v in ("after", "before")
        )
        gen, build = pair(name, "gen_cpu", ".1f"), pair(name, "build_cpu", ".1f")
        print(
            f"   {name:18s} {gen:>11s} {build:>10s}"
            f" {pair(name, 'bounds_ms', '.3g'):>18s} {pair(name, 'prop_c', '.3g'):>15s}"
            f" {pair(name, 'prop_c rest', '.3g'):>15s} {pair(name, 'worst_p95', '.3g'):>18s}"
            f" {viol:>6s}"
        )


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
    t_py = per_call(lambda: python.propagate(0.0, 1.0, x_lo, x_hi, *args), 3, repeat)
    rows = [("railway, Python Dormand-Prince", t_py)]
    if compiled.compiled:
        t_c = per_call(lambda: compiled.propagate(0.0, 1.0, x_lo, x_hi, *args), 2000,
                       repeat)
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
    t_v = per_call(lambda: vessel.propagate(0.0, 1.0, v_lo, v_hi, *v_args), 500, repeat)
    path = "compiled" if vessel.compiled else "Python"
    print(f"   vessel, {path:26s} {t_v * 1e3:9.4f} ms")
    reading = (-0.01, 0.02)  # an acceleration interval (m/s^2)
    t_dn = per_call(
        lambda: python.derived("acceleration", x_lo, x_hi, *args[:4], *reading, args[4]),
        500,
        repeat,
    )
    print("   derived, railway slope from an acceleration, one unbatched call")
    print(f"   numpy kernels (baseline)           {t_dn * 1e3:9.4f} ms")
    if compiled.compiled:
        t_dc = per_call(
            lambda: compiled.derived("acceleration", x_lo, x_hi, *args[:4], *reading, args[4]),
            2000,
            repeat,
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
        timing = timed(lambda pred=pred: pred.bounds_rhs(lo, hi, *tau, VESSEL_THETA, VESSEL_THETA))
        (dlo, dhi), t = timing.result, timing.best
        rows.append((label, dhi[:, 0] - dlo[:, 0], dhi[:, 1] - dlo[:, 1], t))
    print(f"   -- certified optimisation, first {CERTIFIED_BOXES} boxes, one batched call --")
    for label, wx, wy, t in rows:
        print(f"   {label:44s} {np.mean(wx):9.4f} {np.mean(wy):9.4f} {t * 1e3:9.2f} ms")
    excess = np.maximum(rows[1][1] - rows[0][1], rows[1][2] - rows[0][2])
    print(f"   certified minus exact width: mean {np.mean(excess):.2e}, max {np.max(excess):.2e}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--models", help="comma-separated built-in models (default: all)")
    parser.add_argument("--sections", default="1,2,3,4", help="sections to run, e.g. 1 or 2,3")
    parser.add_argument(
        "--quick", action="store_true", help="10^4 boxes, 5 looseness boxes, small budgets"
    )
    parser.add_argument("--boxes", type=int, help="boxes of bounds_rhs (default 10^5)")
    parser.add_argument("--loose-boxes", type=int, help="boxes of the looseness (default 20)")
    parser.add_argument("--budget", type=float, help="CPU s a measurement (default 20)")
    parser.add_argument("--py-budget", type=float, help="CPU s a Python propagate (default 10)")
    parser.add_argument("--gen-timeout", type=float, help="wall s a generation (default 600)")
    parser.add_argument(
        "--before-timeout", type=float, help="wall s a before-generation (default 120)"
    )
    parser.add_argument("--skip-generation", action="store_true", help="skip section 1")
    parser.add_argument("--generate-child", help=argparse.SUPPRESS)
    parser.add_argument("--child-methods", default="", help=argparse.SUPPRESS)
    parser.add_argument("--child-out", help=argparse.SUPPRESS)
    options = parser.parse_args()
    if options.generate_child:
        generate_child(options.generate_child, options.child_methods, options.child_out)
        return
    from cdci_gen.builtin import model_names

    quick = (10_000, 5, 3.0, 2.0, 120.0, 30.0)
    defaults = quick if options.quick else (N_BOXES, 20, 20.0, 10.0, 600.0, 120.0)
    keys = ("boxes", "loose_boxes", "budget", "py_budget", "gen_timeout", "before_timeout")
    for key, value in zip(keys, defaults, strict=True):
        if getattr(options, key) is None:
            setattr(options, key, value)
    options.models = options.models.split(",") if options.models else list(model_names())
    unknown = sorted(set(options.models) - set(model_names()))
    if unknown:
        parser.error(f"not built-in models: {', '.join(unknown)} (see cdci-gen models)")
    sections = set(options.sections.split(","))
    if options.skip_generation:
        sections.discard("1")
    print(f"load average at start: {os.getloadavg()}")
    start = process_cpu(), wall()
    if "1" in sections:
        per_model(options)
    log = railway_log()
    tables = log.tables
    if "2" in sections:
        bounds_rhs(options.repeat, log.predictor, tables, log.truth.track.end)
    if "3" in sections:
        propagate(options.repeat, tables)
    if "4" in sections:
        tightness(options.repeat)
    cpu, seconds = process_cpu() - start[0], wall() - start[1]
    print(
        f"load average at end: {os.getloadavg()}; this run {cpu:.0f} s CPU "
        f"(this process), {seconds:.0f} s wall"
    )


if __name__ == "__main__":
    main()
