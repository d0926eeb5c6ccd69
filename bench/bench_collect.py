"""Benchmark: strategy ``collect`` beside the default order, on the multi-body car.

For each model (``--models``, default multibody_car), generates the
predictor with the default strategies ("default") and with ``collect``
added before ``enclosure`` ("collect"), in the same run, and prints per
variant: generation CPU seconds; the bounds' instruction count; a compiled
``propagate`` over ``--span`` s from the model's representative box (and
from standstill where it has one): steps, evaluations, CPU and microseconds
per evaluation (best of 3), widest interval at the end; then the face-range
looseness median / p95 per bound on ``--boxes`` random boxes
(bench/looseness.py; violations must be 0).

Measured (2-core machine, load ~5; docs/architecture.md): multibody_car
24 462 -> 27 642 instructions; r's looseness p95 0.625 -> 0.528, nothing
looser; over 0.05 s 86 -> 111 steps, widest 55.5 both.

Run: ``python bench/bench_collect.py [--models multibody_car] [--span 0.05] [--boxes 10]``
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from _common import timed
from bench_predictor import _c_run, instructions
from looseness import looseness, print_looseness
from model_boxes import CASES

WITH_COLLECT = ("monotone", "extension", "piecewise", "analytic", "centered", "abs", "collect",
                "enclosure")


def variant(name: str, methods, folder: Path) -> tuple[Path, float]:
    """Generate ``name``'s predictor into ``folder``: (path, CPU s)."""
    from cdci_gen import generate
    from cdci_gen.builtin import model_file
    from cdci_gen.model import load_model_file

    path = model_file(name)
    model = load_model_file(path)["model"]
    timing = timed(lambda: generate(model, folder, model_path=path, methods=methods))
    return timing.result, timing.best_cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", default="multibody_car")
    parser.add_argument("--span", type=float, default=0.05)
    parser.add_argument("--boxes", type=int, default=10)
    options = parser.parse_args()
    from cdci_gen import load_predictor
    from cdci_gen.builtin import model_file
    from cdci_gen.model import load_model_file

    for name in options.models.split(","):
        case = CASES[name]
        tables = case.tables() if case.tables else None
        folder = Path(tempfile.mkdtemp())
        paths = {}
        print(f"{name}:")
        for label, methods in (("default", None), ("collect", WITH_COLLECT)):
            paths[label], cpu = variant(name, methods, folder / label)
            pred = load_predictor(paths[label])
            print(f"   {label:8s} generation {cpu:.1f} s CPU; bounds {instructions(pred)}")
            for which in ("box", "standstill"):
                box = getattr(case, which)
                if box is None:
                    continue
                runs = [_c_run(pred, options.span, box, tables, 10**6) for _ in range(3)]
                ok, code, cpu, steps, evals, _, widest = min(runs, key=lambda r: r[2])
                print(
                    f"      propagate {options.span:g} s from {which}: "
                    f"{'ok' if ok else f'code {code}'}, {int(steps)} steps, {int(evals)} "
                    f"evaluations, {cpu * 1e3:.1f} ms CPU ({cpu / evals * 1e6:.2f} us each), "
                    f"widest {widest:.3g}"
                )
        model = load_model_file(model_file(name))["model"]
        boxes = case.boxes(np.random.default_rng(3), options.boxes)
        functions = case.functions() if case.functions else None
        result, violations = looseness(
            model, paths, boxes, np.random.default_rng(4), tables=tables, functions=functions,
            samples=1000,
        )
        print_looseness(f"{name}: face-range looseness", result, violations, None)


if __name__ == "__main__":
    main()
