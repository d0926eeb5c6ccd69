"""Benchmark: CommonRoad's single-track car as published beside its hand-simplified form.

Generates, in the same run, the predictor of models/car.py (CommonRoad's
expressions as published, "published") and of bench/car_simplified.py (the
same model with its two long dynamic rates simplified by hand, "hand"), and
prints per variant: generation CPU seconds; the bounds' instruction count;
the compiled bounds' cost inside ``propagate`` (CPU microseconds per
evaluation and evaluations per second, best of ``--repeat`` runs over
``--span`` s from the model's representative box at 15 m/s, and from
standstill); then the face-range looseness median / p95 per bound on
``--boxes`` random boxes (bench/looseness.py; violations must be 0).
The generator's target (issue 24): "published" as fast as "hand" and at
most as loose.

Measured (2-core machine, load ~5, ``--boxes 10``), before the common
factors were taken out (analysis/factor.py) / after: published 11 983 /
11 797 instructions, 5.80 / 5.44 us per evaluation from the box at 15 m/s,
worst looseness p95 of psi_dot 1.28 / 0.70, of beta 0.54 / 0.40; hand
11 847 / 11 797, 5.35 / 5.46 us, 0.70 / 0.70 and 0.40 / 0.40: the
generator now writes the hand form, to the instruction. ``--committed all
--against`` main's generated/ before the change: car and multibody_car
changed (multi-body 24 462 -> 23 746 instructions, r's p95 0.68 -> 0.32,
86 -> 78 steps over 0.05 s), the five others identical; largest increase
of a box's looseness 6e-15 (rounding).

With ``--committed a,b`` (``all``: every built-in model), instead: per
model, the committed predictor ``generated/NAME.py`` ("committed"; with
``--against DIR`` the one in DIR, e.g. another checkout's) beside the one
today's generator writes ("fresh"): instruction counts, ``propagate`` as
above and the looseness per bound on the same boxes and face samples, the
largest difference printed (a positive one: a bound got looser).

Run: ``python bench/bench_simplify.py [--span 0.1] [--repeat 5] [--boxes 20]``
or ``python bench/bench_simplify.py --committed all [--against DIR] [--boxes 10]``
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from _common import timed
from bench_predictor import _c_run, instructions
from looseness import REFINED, SAMPLES, looseness, print_looseness
from model_boxes import CASES

HERE = Path(__file__).resolve().parent
#: Per-model face sampling (samples, L-BFGS-B refinements), as bench/bench_predictor.py's.
SAMPLING = {"multibody_car": (1000, 0)}


def variant(path: Path, folder: Path):
    """Generate the model file at ``path`` into ``folder``: (model, predictor path, CPU s)."""
    from cdci_gen import generate
    from cdci_gen.model import load_model_file

    model = load_model_file(path)["model"]
    timing = timed(lambda: generate(model, folder, model_path=path))
    return model, timing.result, timing.best_cpu


def propagate(label: str, pred, case, span: float, repeat: int) -> None:
    """Print a compiled ``propagate`` over ``span`` s from the case's boxes, best of ``repeat``."""
    tables = case.tables() if case.tables else None
    for which in ("box", "standstill"):
        box = getattr(case, which)
        if box is None:
            continue
        runs = [_c_run(pred, span, box, tables, 10**6) for _ in range(repeat)]
        ok, code, cpu, steps, evals, _, widest = min(runs, key=lambda r: r[2] / r[4])
        each = cpu / evals
        print(
            f"   {label:10s} propagate {span:g} s from {which}: "
            f"{'ok' if ok else f'code {code}'}, {int(steps)} steps, {int(evals)} "
            f"evaluations, {each * 1e6:.2f} us each ({1 / each:,.0f} /s), widest {widest:.3g}"
        )


def committed(names: list[str], against: Path, n_boxes: int, span: float, repeat: int) -> None:
    """Per model: the committed predictor beside a fresh generation: instructions,
    ``propagate`` and looseness (where they differ)."""
    from cdci_gen import load_predictor
    from cdci_gen.builtin import model_file
    from cdci_gen.model import load_model_file

    folder = Path(tempfile.mkdtemp())
    for name in names:
        case = CASES[name]
        path = model_file(name)
        paths = {"committed": against / f"{name}.py"}
        model, paths["fresh"], cpu = variant(path, folder)
        same = paths["committed"].read_bytes() == paths["fresh"].read_bytes()
        counts = {label: instructions(load_predictor(p)) for label, p in paths.items()}
        print(f"{name}: fresh generation {cpu:.1f} s CPU; {'identical' if same else 'changed'}; "
              f"bounds {counts['committed']} -> {counts['fresh']}")
        if same:
            continue
        for label, p in paths.items():
            propagate(label, load_predictor(p), case, span, repeat)
        samples, refined = SAMPLING.get(name, (SAMPLES, REFINED))
        rng = np.random.default_rng(9)
        result, violations = looseness(
            load_model_file(path)["model"], paths, case.boxes(rng, n_boxes), rng,
            tables=case.tables() if case.tables else None,
            functions=case.functions() if case.functions else None,
            samples=samples, refined=refined,
        )
        print_looseness(f"looseness per bound, {n_boxes} boxes", result, violations, target=None)
        worst = max(
            float(np.max(result["fresh"][key] - result["committed"][key]))
            for key in result["fresh"] if result["fresh"][key].size
        )
        print(f"   largest increase of a box's looseness, fresh - committed: {worst:.3g}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--span", type=float, default=0.1)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--boxes", type=int, default=20)
    parser.add_argument("--committed", default=None)
    parser.add_argument("--against", type=Path, default=HERE.parent / "generated")
    options = parser.parse_args()
    if options.committed:
        names = list(CASES) if options.committed == "all" else options.committed.split(",")
        committed(names, options.against, options.boxes, options.span, options.repeat)
        return
    from cdci_gen import load_predictor
    from cdci_gen.builtin import model_file

    case = CASES["car"]
    folder = Path(tempfile.mkdtemp())
    files = {"published": model_file("car"), "hand": HERE / "car_simplified.py"}
    paths, model = {}, None
    for label, path in files.items():
        model, paths[label], cpu = variant(path, folder / label)
        pred = load_predictor(paths[label])
        print(f"{label:10s} generation {cpu:.1f} s CPU; bounds {instructions(pred)}")
        propagate(label, pred, case, options.span, options.repeat)
    boxes = case.boxes(np.random.default_rng(7), options.boxes)
    result, violations = looseness(model, paths, boxes, np.random.default_rng(8))
    print_looseness("face-range looseness", result, violations, target=None)


if __name__ == "__main__":
    main()
