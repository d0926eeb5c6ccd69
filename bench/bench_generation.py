"""Benchmark: generation time against model size, with the budget on symbolic work.

Synthetic chains of n states (n = 4 ... 64), each rate a tire-like term of
about 67 operations (2010 for 30 states) coupling a state to its neighbours (a saturating
magic-formula force of a slip difference, its load, a damping and an
input), so that the model's total operation count grows linearly with n;
plus a 30-state chain of about 2000 operations and models/multibody_car.py
(29 states, 1484 operations). Prints per model: states, total operations,
CPU and wall seconds of ``analyze`` + ``render`` (the whole of
``generate`` but the file write), CPU milliseconds per operation, and the
budget lines of the report (how many face problems had a cap fire).

Targets (issue 9): the 30-state, ~2000-operation model in under 60 s;
time at most about linear in the total operation count (the last column
about constant). Baseline: the pre-budget strategies do not return on such
rates (a single 487-operation tire force ran over 120 s), so there is no
before column; ``--methods enclosure`` (natural extension only) is timed
beside each model as the floor of what any generation costs.

CPU time is the figure to read on a shared machine (wall time includes
waiting for a core).

Then (``--large``, issue 24's shape) a synthetic 29-state model of about
16 000 operations (tree count) with a dozen Piecewise rates and long shared
subexpressions (:func:`piecewise_heavy`: four tire forces, each a magic
formula switched on the slip's sign and a stiction speed, reused by the
body and wheel rates), generated in a child process stopped after
``--timeout`` s of CPU (``RLIMIT_CPU``), with the default strategies and with
``--methods enclosure``: CPU seconds and peak memory, or where it stopped.
Issue 24's targets: under 120 s and 1 GB (default), under 20 s
(enclosure). The generator of the checkout is the one measured (run the
file from another checkout for a before column). Measured (2-core machine
at load ~5): before the fold cap (``budget.FOLD_COMBINATIONS``) the default
strategies did not finish in 200 s of CPU (59 s went to folding the first
rate's four 3-branch forces); with it 33.9 s of CPU, peak RSS 101 MB;
``--methods enclosure`` 2.5-2.6 s; with the IR a DAG and the model-wide
allowance (issue 24, load ~9) 29.8 s and 89 MB, enclosure 1.2 s.

Then (``--scaling``) two families of that shape from 1k to 35k operations,
each size generated in a child (CPU s, peak RSS), beside ``--baseline``'s
generator (another checkout), with the fitted exponent of CPU time and
memory against the distinct and the tree count of operations. Measured
(load ~9; CPU s, this / the session's start, 53a706d, in the same run):
wheels 1-8 (4 072-32 441 tree, 119-761 distinct operations) 25.8 / 128.3,
31.1 / 31.8, 28.8 / 35.6, 63.5 / 80.8 s, peak 93 / 103 ... 114 / 138 MB;
platoon 1-2 (1 083-2 168) 13.3 / 45.5, 25.6 / 98.8 s. A later run of the
final code alone: wheels 24.7, 32.6, 29.8, 66.7 s (CPU ~ ops^0.47 distinct,
^0.42 tree; peak RSS ^0.16); platoon 1, 2, 4 (1 083-4 338 operations) 14.8,
25.6, 40.4 s (CPU ~ ops^0.72). The wheels family's cost is that of its
wheel rates (a 133-operation tire slip rate takes 4.5 s: sign proofs and
derivatives of its Piecewise branches), so it is linear in the wheels; the
summed body rates past the caps cost little.

Platoon to 32 cars (``--families platoon``, this = a69c001's generator,
baseline = the session's start afb5680, second worktrees, one run, load
5-14, CPU s / peak MB): 1 083 tree ops 10.9 / 74 and 11.5 / 73; 2 168 21.2
/ 87, 22.5 / 85; 4 338 44.7 / 106, 40.2 / 102; 8 678 76.0 / 143, 87.3 /
133; 17 358 153.0 / 220, 173.2 / 199; 34 718 (3 583 distinct) 319.2 / 372
(a child of its own, beside the others), 340.2 / 327. CPU ~ ops^0.96
(this) and ^0.98 (start); peak RSS ~ ops^0.46 and ^0.42, ^0.88 and ^0.86
above the interpreter's 60 MB: linear, nothing faster. Again at the end
of session 4 (87d92bd: the abs fold capped, one-end face problems; one
run, ``--scaling --families platoon --largest 32``, the test suite on the
other core for the first five sizes): 1 083 ops 7.8 s / 76 MB, 2 168 14.1
/ 92, 4 338 32.4 / 125, 8 678 70.3 / 188, 17 358 134.8 / 314, 34 718
275.6 / 563: faster at every size, CPU ~ ops^1.04 (the smallest sizes
gained most), peak RSS ~ ops^0.58, ^0.99 above the interpreter's 60 MB.

Then (``--commonroad [--baseline CHECKOUT] [--boxes 20]``) issue 24's own
model: CommonRoad's ``vehicle_dynamics_mb`` as a user transcribes it
(bench/commonroad_mb.py: 29 states, 17 917 operations, 923 distinct, the
yaw rate's 4 601 the largest, 15 rates holding Piecewise), generated in a
child with the default strategies and with ``--methods enclosure`` (CPU s of
analyze + render + write, peak RSS), its C path built in a fresh cache (wall
and CPU s, the compilers' included), and for this checkout ``--boxes``
random boxes around the package's initial states (``init_mb``, 5-25 m/s)
whose faces are sampled against the lambdified rates (misses, infinite
bounds) and whose compiled CasADi bounds are compared with numpy's.
Measured (one run, load 6-12, this = the abs strategy's fold capped,
baseline = the session's start afb5680, second worktree): default 14.6 s CPU,
92 MB, compile 6.4 s wall / 2.4 s CPU, against 160.3 s, 203 MB, 93.8 s wall
/ 16.4 s CPU (its abs strategy folded the wheel rates' camber |gamma| among
their switches into branches of up to 39 424 operations); enclosure 4.0 s,
134 MB, compile 7.9 s wall, against 4.3 s, 138 MB, 8.3 s; faces of 20
boxes: 0 misses, 0 infinite bounds, compiled bounds equal to numpy's on all.

Run: ``python bench/bench_generation.py [--max-states 64] [--large] [--scaling
[--baseline CHECKOUT] [--largest 8] [--families platoon]] [--commonroad
[--baseline CHECKOUT]] [--timeout 300]``
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
from pathlib import Path

import sympy as sp

from _common import children_cpu, timed

ROOT = Path(__file__).resolve().parents[1]


def chain(n: int):
    """A synthetic chain of n states, each rate about 67 operations (2010 for 30 states)."""
    from cdci_gen import Model

    x = sp.symbols(f"x0:{n}")
    u = sp.Symbol("u")
    mu, c = sp.symbols("mu c")
    rhs = []
    for i in range(n):
        left, right = x[i - 1], x[(i + 1) % n]
        slip = sp.Rational(1, 2) * (right - x[i]) + sp.Rational(1, 10) * left
        force = sp.sin(
            sp.Rational(13, 10)
            * sp.atan(10 * slip - sp.Rational(1, 2) * (10 * slip - sp.atan(10 * slip)))
        )
        load = sp.Max(0, 1 + sp.Rational(1, 5) * left - sp.Rational(1, 5) * right)
        weight = sp.cos(sp.Rational(6, 5) * sp.atan(7 * sp.cos(sp.atan(9 * x[i])) * left))
        drive = sp.sin(sp.Rational(8, 5) * sp.atan(11 * (x[i] - left) / (1 + right**2 / 10)))
        rhs.append(
            mu * load * (force * weight + drive * 3 / 10)
            - c * x[i] * sp.Abs(right) * (1 + x[i] ** 2 / 4)
            + u * sp.cos(left - x[i] / 3) / (2 + sp.sin(right))
        )
    return Model(
        name=f"chain{n}",
        states=list(x),
        rhs=rhs,
        inputs=[u],
        parameters=[mu, c],
        domain={mu: (0, 2), c: (0, sp.oo)},
    )


#: Body rates of :func:`piecewise_heavy` that sum every wheel's force and moment.
SUMMED = 5


def piecewise_heavy(wheels: int = 4, bodies: int = 17, summed: int = SUMMED, suffix: str = ""):
    """A 29-state model of about 16 000 operations, 12 rates holding Piecewise switches.

    Per wheel: spin ``om``, slip ``k`` and suspension travel ``z`` (3 states),
    with a tire force that switches on the sign of the slip speed and below a
    stiction speed (a Piecewise of 3 branches); the body's ``bodies`` rates
    (speeds, rates, angles), the first ``summed`` of them summing every
    wheel's force and moment, the others coupling neighbours; the
    parameters are per wheel (stiffness, shape, load, radius). Shared
    subexpressions (the forces) occur in many rates, so the tree count is far
    above the number of distinct operations. ``suffix`` is appended to every
    name (the copies of :func:`platoon`).
    """
    from cdci_gen import Model

    body = tuple(sp.Symbol(f"b{i}{suffix}") for i in range(bodies))
    vx, vy, r = body[0], body[1], body[2]
    u = sp.symbols(f"u0{suffix} u1{suffix}")
    states, rhs, parameters, domain = list(body), [], [], {}
    forces, moments = [], []
    wheel_rates = []
    for w in range(wheels):
        om, k, z = sp.symbols(f"om{w}{suffix} k{w}{suffix} z{w}{suffix}")
        c_b, c_c, c_d, rad, f_z = (sp.Symbol(f"{n}{w}{suffix}") for n in ("B", "C", "D", "R", "Fz"))
        parameters += [c_b, c_c, c_d, rad, f_z]
        domain.update({c_b: (0, sp.oo), c_c: (0, 2), c_d: (0, sp.oo), rad: (0, sp.oo)})
        domain[f_z] = (0, sp.oo)
        arm = sp.Rational(11 + w, 10)
        speed = vx + (-1) ** w * arm * r - rad * om
        load = f_z + sp.Rational(3, 2) * z - sp.Rational(1, 5) * vy * r
        slip = k + sp.Rational(1, 20) * speed
        magic = c_d * load * sp.sin(c_c * sp.atan(c_b * slip - sp.Rational(1, 2) * (
            c_b * slip - sp.atan(c_b * slip))))
        force = sp.Piecewise(
            (-magic, speed < -sp.Rational(1, 10)),
            (magic * speed * 10, speed < sp.Rational(1, 10)),
            (magic, True),
        )
        forces.append(force)
        angle = body[3 + w % 6]
        moments.append(arm * force * sp.cos(angle) - rad * force * sp.sin(angle))
        wheel_rates += [
            (om, (u[0] - rad * force) / (1 + rad**2)),
            (k, -speed * k / (1 + sp.Abs(vx)) + force / (1 + f_z)),
            (z, -z * (1 + z**2) + load * sp.Rational(1, 100) - vy * r * sp.Rational(1, 10)),
        ]
    total_force, total_moment = sp.Add(*forces), sp.Add(*moments)
    for i, s in enumerate(body):
        neighbour = body[(i + 1) % bodies]
        if i < summed:
            mix = sp.cos(neighbour) * total_force + sp.sin(s) * total_moment
            mix += sp.sin(neighbour - s) * total_force * total_moment / (1 + s**2)
        else:
            mix = sp.sin(neighbour - s) * (1 + neighbour**2) - sp.atan(s * neighbour)
        drive = u[1] if i == 0 else 0
        rhs.append(mix * sp.Rational(1, 1000 + i) - s * sp.Rational(1, 10) + drive)
    for s, rate in wheel_rates:
        states.append(s)
        rhs.append(rate)
    return Model(
        name="piecewise_heavy",
        states=states,
        rhs=rhs,
        inputs=list(u),
        parameters=parameters,
        domain=domain,
    )


def platoon(copies: int):
    """``copies`` small piecewise-heavy cars (one wheel, five body rates, one summing), in a row.

    Each car's speed rate follows the one ahead (a coupling term), so the
    model is one system; its size grows linearly with ``copies`` in both the
    tree count and the number of distinct operations (about 1 200 and 200 per car).
    """
    from cdci_gen import Model

    states, rhs, inputs, parameters, domain = [], [], [], [], {}
    ahead = None
    for c in range(copies):
        car = piecewise_heavy(1, 5, summed=1, suffix=f"_{c}")
        rates = list(car.rhs)
        if ahead is not None:
            rates[0] += (ahead - car.states[0]) * sp.Rational(1, 10)
        ahead = car.states[0]
        states += car.states
        rhs += rates
        inputs += car.inputs
        parameters += car.parameters
        domain.update(car.domain)
    return Model(
        name=f"platoon{copies}",
        states=states,
        rhs=rhs,
        inputs=inputs,
        parameters=parameters,
        domain=domain,
    )


#: The scaling families: name -> (sizes, model of a size).
FAMILIES = {
    "wheels": ((1, 2, 4, 8), lambda n: piecewise_heavy(n, 4 * n + 1)),
    "platoon": ((1, 2, 4, 8, 16, 32), platoon),
}


def distinct_ops(model) -> int:
    """The distinct operations of the rates: nodes of their DAG that are not atoms."""
    seen: set = set()
    stack = list(model.rhs)
    while stack:
        node = stack.pop()
        if node.args and node not in seen:
            seen.add(node)
            stack.extend(node.args)
    return len(seen)


def _scale_child(spec: str) -> None:
    """Generate one model of a family (``name:size``); print CPU s and peak RSS MB."""
    name, size = spec.split(":")
    model = FAMILIES[name][1](int(size))
    cpu, _, _ = generation_timed(model)
    print(f"{cpu:.2f} {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f}")


def _measured(spec: str, checkout: Path | None, timeout: float) -> tuple | None:
    """(CPU s, peak MB) of one generation in a child by ``checkout``'s generator (None: stopped)."""
    env = dict(os.environ)
    if checkout is not None:
        env["PYTHONPATH"] = str(checkout)

    def limit() -> None:  # in the child: stopped by SIGXCPU after ``timeout`` s of CPU
        resource.setrlimit(resource.RLIMIT_CPU, (int(timeout), int(timeout) + 1))

    done = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--scale-child", spec],
        capture_output=True,
        text=True,
        preexec_fn=limit,
        env=env,
    )
    if done.returncode != 0:
        return None
    cpu, peak = done.stdout.split()[-2:]
    return float(cpu), float(peak)


def _exponent(sizes: list, values: list) -> float:
    """The least-squares slope of log(value) against log(size)."""
    import numpy as np

    return float(np.polyfit(np.log(sizes), np.log(values), 1)[0])


def scaling(
    timeout: float, baseline: Path | None, largest: int = 32, families: tuple = tuple(FAMILIES)
) -> None:
    """Generation CPU and peak memory against model size, per family, beside a baseline checkout.

    Sizes above ``largest`` (wheels or cars) are skipped, and families not in ``families``.
    """
    columns = [("this", None)] + ([("baseline", baseline)] if baseline else [])
    print("generation (analyze + render, default strategies) against model size")
    header = f"   {'family':8s} {'n':>3s} {'states':>6s} {'tree ops':>9s} {'distinct':>8s}"
    for label, _ in columns:
        header += f" {label + ' CPU s':>16s} {'MB':>5s}"
    print(header)
    for family, (sizes, build) in FAMILIES.items():
        if family not in families:
            continue
        results: dict = {label: [] for label, _ in columns}
        for n in (n for n in sizes if n <= largest):
            model = build(n)
            tree, distinct = total_ops(model), distinct_ops(model)
            line = f"   {family:8s} {n:3d} {len(model.states):6d} {tree:9d} {distinct:8d}"
            for label, checkout in columns:
                found = _measured(f"{family}:{n}", checkout, timeout)
                if found is None:
                    line += f" {'stopped':>16s} {'':>5s}"
                else:
                    line += f" {found[0]:16.1f} {found[1]:5.0f}"
                    results[label].append((tree, distinct, *found))
            print(line, flush=True)
        for label, rows in results.items():
            if len(rows) < 2:
                continue
            tree, distinct, cpu, peak = (list(column) for column in zip(*rows, strict=True))
            print(
                f"   {family} {label}: CPU ~ ops^{_exponent(distinct, cpu):.2f} (distinct), "
                f"^{_exponent(tree, cpu):.2f} (tree); peak RSS ~ "
                f"ops^{_exponent(distinct, peak):.2f} (over {len(rows)} sizes)"
            )


def _child(methods: str | None) -> None:
    """Generate :func:`piecewise_heavy` and print CPU seconds (run in a child process)."""
    model = piecewise_heavy()
    cpu, _, capped = generation_timed(model, methods.split(",") if methods else None)
    print(f"{cpu:.1f} {capped}")


def large(timeout: float) -> None:
    """The piecewise-heavy model, default strategies and ``--methods enclosure``, in children."""
    model = piecewise_heavy()
    pieces = sum(f.has(sp.Piecewise) for f in model.rhs)
    distinct = len(sp.cse(list(model.rhs), order="canonical")[0])
    print(
        f"piecewise-heavy model: {len(model.states)} states, {total_ops(model)} operations "
        f"(tree count), {pieces} rates with a Piecewise, {distinct} shared subexpressions (cse)"
    )
    for label, methods in (("default", ""), ("enclosure", "enclosure")):
        before = children_cpu()
        command = [sys.executable, __file__, "--child", methods or "default"]

        def limit() -> None:  # in the child: stopped by SIGXCPU after ``timeout`` s of CPU
            resource.setrlimit(resource.RLIMIT_CPU, (int(timeout), int(timeout) + 1))

        done = subprocess.run(command, capture_output=True, text=True, preexec_fn=limit)
        cpu = children_cpu() - before
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        if done.returncode == 0:
            result = f"{done.stdout.split()[0]} s CPU"
        elif done.returncode < 0:
            result = f"not finished in {timeout:g} s of CPU (stopped)"
        else:
            result = f"failed: {done.stderr.strip().splitlines()[-1][:120]}"
        print(f"   {label:10s} analyze + render: {result} (child CPU {cpu:.1f} s, peak RSS "
              f"of the children so far {peak:.0f} MB)")
    print("   targets (issue 24): default under 120 s and 1 GB, enclosure under 20 s")


def _commonroad_generate(spec: str) -> None:
    """Generate bench/commonroad_mb.py (``methods`` or ``default``) into ``out``; print CPU, MB.

    Run in a child; ``spec`` is ``methods:out``. The model is built before the
    clock starts (its sympy construction, ~1.8 s, is the model file's).
    """
    import commonroad_mb

    from cdci_gen.analysis import analyze
    from cdci_gen.emit import render

    methods, out = spec.split(":", 1)
    model = commonroad_mb.model

    def generation():
        filename, contents = render(analyze(model, None if methods == "default" else [methods]))
        (Path(out) / filename).write_text(contents)

    cpu = timed(generation).best_cpu
    print(f"{cpu:.2f} {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f}")


def _commonroad_compile(path: str) -> None:
    """Build a generated module's C path in a fresh cache; print wall and CPU s (with compilers)."""
    import tempfile
    import time

    os.environ["CDCI_GEN_CACHE"] = tempfile.mkdtemp(prefix="bench-generation-cache-")
    from cdci_gen.runtime import load_predictor

    start = time.perf_counter()
    compiled = load_predictor(path, compile=True).compiled
    wall = time.perf_counter() - start
    cpu = sum(
        getattr(resource.getrusage(who), part)
        for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
        for part in ("ru_utime", "ru_stime")
    )
    print(f"{wall:.2f} {cpu:.2f} {compiled}")


def _child_run(flag: str, spec: str, checkout: Path | None, timeout: float) -> list | None:
    """This script's ``flag spec`` in a child stopped after ``timeout`` s of CPU: its last line."""
    env = dict(os.environ)
    if checkout is not None:
        env["PYTHONPATH"] = str(checkout)

    def limit() -> None:  # in the child: stopped by SIGXCPU after ``timeout`` s of CPU
        resource.setrlimit(resource.RLIMIT_CPU, (int(timeout), int(timeout) + 1))

    done = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), flag, spec],
        capture_output=True, text=True, preexec_fn=limit, env=env,
    )
    if done.returncode != 0:
        return None
    return done.stdout.split("\n")[-2].split()


def commonroad_faces(path: Path, boxes: int, samples: int, seed: int) -> tuple:
    """Sampled faces of the generated CommonRoad car against its lambdified rates.

    Random boxes around the package's own initial states (``init_mb``) of a
    car at 5-25 m/s (widths 1e-4 to 1e-2 of each quantity's scale, inputs
    and parameters too), each face sampled at ``samples`` points and its
    corners. Returns (boxes checked, boxes refused: a bound undefined there,
    faces whose bound misses a sampled rate, faces whose bound is infinite,
    boxes where the compiled path's CasADi Function, ``compiled.bounds_function``,
    differs from the numpy bounds by more than 1e-12 relative).
    """
    import commonroad_mb
    import numpy as np
    from vehiclemodels.init_mb import init_mb

    from cdci_gen.errors import BoundingError
    from cdci_gen.runtime import load_predictor

    model = commonroad_mb.model
    def select(conditions, choices, default=np.nan):
        # numpy.select wants arrays of booleans: a constant True broadcast, and a
        # condition that is itself a Piecewise of booleans (a select of floats) cast
        shaped = np.broadcast_arrays(*conditions, *choices)
        flags = [c.astype(bool) for c in shaped[: len(conditions)]]
        return np.select(flags, shaped[len(conditions):], default)

    fn = sp.lambdify(model.symbols, model.rhs, [{"select": select}, "numpy"], cse=True)
    import importlib.util

    from cdci_gen.runtime.compiled import bounds_function

    predictor = load_predictor(path, compile=False)
    spec = importlib.util.spec_from_file_location("commonroad_mb_generated", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    function = bounds_function(module)
    rng = np.random.default_rng(seed)
    n, checked, refused, misses, infinite, differ = len(model.states), 0, 0, 0, 0, 0
    p = commonroad_mb._vehicle2()
    for _ in range(boxes):
        start = [0, 0, rng.uniform(-0.1, 0.1), rng.uniform(5, 25), 0.3, rng.uniform(-0.3, 0.3),
                 rng.uniform(-0.05, 0.05)]
        centre = np.array(list(init_mb(start, p)) + [rng.uniform(-0.4, 0.4), rng.uniform(-5, 5)])
        width = 10 ** rng.uniform(-4, -2) * (np.abs(centre) + 0.1)
        lo, hi = centre - width, centre + width
        try:
            dlo, dhi = predictor.bounds_rhs(lo[:n], hi[:n], lo[n:], hi[n:], [], [])
        except BoundingError:
            refused += 1
            continue
        checked += 1
        infinite += int(np.sum(~np.isfinite(dlo)) + np.sum(~np.isfinite(dhi)))
        values = function(lo[:n], hi[:n], lo[n:], hi[n:], [], [], [])
        clo, chi = (np.array(v).ravel() for v in values[:2])
        differ += not (np.allclose(clo, dlo, rtol=1e-12, atol=0)
                       and np.allclose(chi, dhi, rtol=1e-12, atol=0))
        for i in range(n):
            for side in ("lo", "hi"):
                points = rng.uniform(lo, hi, size=(samples, len(lo)))
                points[:, i] = lo[i] if side == "lo" else hi[i]
                values = np.broadcast_to(np.asarray(fn(*points.T)[i], float), (samples,))
                scale = 1 + np.max(np.abs(values))
                if side == "lo" and dlo[i] > np.min(values) + 1e-9 * scale:
                    misses += 1
                if side == "hi" and dhi[i] < np.max(values) - 1e-9 * scale:
                    misses += 1
    return checked, refused, misses, infinite, differ


def commonroad(timeout: float, baseline: Path | None, boxes: int) -> None:
    """Issue 24's figures on CommonRoad's multi-body car (bench/commonroad_mb.py), per checkout."""
    import tempfile

    import commonroad_mb

    model = commonroad_mb.model
    pieces = sum(f.has(sp.Piecewise) for f in model.rhs)
    print(
        f"CommonRoad vehicle_dynamics_mb (vehicle 2): {len(model.states)} states, "
        f"{total_ops(model)} operations (tree count), {distinct_ops(model)} distinct, "
        f"{pieces} rates with a Piecewise, largest rate {max(map(total_ops_of, model.rhs))}"
    )
    columns = [("this", None)] + ([("baseline", baseline)] if baseline else [])
    with tempfile.TemporaryDirectory() as tmp:
        for label, checkout in columns:
            for methods in ("default", "enclosure"):
                out = Path(tmp) / f"{label}-{methods}"
                out.mkdir()
                found = _child_run("--commonroad-generate", f"{methods}:{out}", checkout, timeout)
                if found is None:
                    print(f"   {label:8s} {methods:9s} generation: not finished in {timeout:g} s "
                          "of CPU (stopped) or failed")
                    continue
                line = (f"   {label:8s} {methods:9s} generation {float(found[0]):7.1f} s CPU, "
                        f"peak RSS {float(found[1]):5.0f} MB")
                path = out / "commonroad_mb.py"
                built = _child_run("--commonroad-compile", str(path), checkout, timeout)
                if built is None:
                    line += "; compile failed or stopped"
                else:
                    line += f"; compile {float(built[0]):5.1f} s wall, {float(built[1]):5.1f} s CPU"
                if label == "this" and boxes:
                    checked, refused, misses, infinite, differ = commonroad_faces(
                        path, boxes, 200, 5
                    )
                    line += (f"; faces of {checked} boxes ({refused} refused): {misses} misses, "
                             f"{infinite} infinite, compiled bounds differing on {differ}")
                print(line, flush=True)
    print("   targets (issue 24): default under 120 s and 1 GB, enclosure under 20 s, "
          "compile under 60 s")


def total_ops_of(rate) -> int:
    from cdci_gen.analysis.budget import ops

    return ops(rate)


def generation_timed(model, methods=None) -> tuple:
    """(CPU s, wall s, budget lines) of analyze + render of ``model``."""
    from cdci_gen.analysis import analyze
    from cdci_gen.emit import render

    def generation():
        analysis = analyze(model, methods)
        render(analysis)
        return analysis

    timing = timed(generation)
    analysis, cpu, wall = timing.result, timing.best_cpu, timing.best
    capped = sum(
        any(note.startswith("budget:") for note in side.notes)
        for item in analysis.states
        for side in (item.lower, item.upper)
    )
    return cpu, wall, capped


def total_ops(model) -> int:
    from cdci_gen.analysis.budget import ops

    return sum(ops(f) for f in model.rhs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-states", type=int, default=64)
    parser.add_argument("--large", action="store_true", help="the piecewise-heavy model only")
    parser.add_argument("--timeout", type=float, default=300.0)
    parser.add_argument("--scaling", action="store_true", help="the scaling families only")
    parser.add_argument(
        "--baseline", type=Path, help="a checkout whose generator is measured beside (--scaling)"
    )
    parser.add_argument(
        "--largest", type=int, default=32, help="largest size of a family (--scaling)"
    )
    parser.add_argument(
        "--families", default=",".join(FAMILIES), help="families measured, comma-separated"
    )
    parser.add_argument(
        "--commonroad", action="store_true", help="CommonRoad's multi-body car (issue 24) only"
    )
    parser.add_argument(
        "--boxes", type=int, default=20, help="boxes of sampled faces (--commonroad)"
    )
    parser.add_argument("--child", help=argparse.SUPPRESS)
    parser.add_argument("--commonroad-generate", help=argparse.SUPPRESS)
    parser.add_argument("--commonroad-compile", help=argparse.SUPPRESS)
    parser.add_argument("--scale-child", help=argparse.SUPPRESS)
    options = parser.parse_args()
    if options.child:
        _child(None if options.child == "default" else options.child)
        return
    if options.scale_child:
        _scale_child(options.scale_child)
        return
    if options.commonroad_generate:
        _commonroad_generate(options.commonroad_generate)
        return
    if options.commonroad_compile:
        _commonroad_compile(options.commonroad_compile)
        return
    if options.commonroad:
        commonroad(options.timeout, options.baseline, options.boxes)
        return
    if options.scaling:
        scaling(options.timeout, options.baseline, options.largest,
                tuple(options.families.split(",")))
        return
    if options.large:
        large(options.timeout)
        return
    from cdci_gen.model import load_model_file

    models = [chain(n) for n in (4, 8, 16, 30, 32, 64) if n <= options.max_states]
    models.append(load_model_file(ROOT / "models" / "multibody_car.py")["model"])
    print("generation time (analyze + render) against model size")
    print(
        f"   {'model':14s} {'states':>6s} {'ops':>6s} {'CPU s':>8s} {'wall s':>8s}"
        f" {'CPU ms/op':>10s} {'capped faces':>13s} {'enclosure CPU s':>16s}"
    )
    for model in models:
        cpu, wall, capped = generation_timed(model)
        floor, _, _ = generation_timed(model, ["enclosure"])
        ops = total_ops(model)
        faces = 2 * len(model.states)
        print(
            f"   {model.name:14s} {len(model.states):6d} {ops:6d} {cpu:8.2f} {wall:8.2f}"
            f" {1e3 * cpu / ops:10.2f} {capped:6d} of {faces:3d} {floor:16.2f}"
        )
    print("   target: chain30 (~2000 ops) under 60 s; CPU ms/op about constant (linear growth)")


if __name__ == "__main__":
    main()
