"""Benchmark: coverage on every model with a scenario, calibrated and overconfident.

For each model (the railway on its study's truth; the vessel, the car when
``models/car.py`` exists, and the tutorial's unicycle, docs/your-own-vehicle.md,
on the truth simulator of docs/simulation.md) and each error law (uniform,
Gaussian, skew) at per-reading risk 1e-2, a campaign of ``--runs`` runs of
``--duration`` s: the claims must be met (``cdci-gen coverage`` would exit
0); then the same with every window half its calibrated width
(``--narrow 0.5``), which must be caught (exit 1). Prints one row per
campaign: the verdict, the quantity with the largest misses/expected ratio,
the share of the states' instants reported from a finite-memory window
(the car's scenario; docs/correction.md), lockstep or not, and the wall
and CPU time (this process and its workers). A campaign whose runs stop by
a condition (diverged bounds) audits nothing after it and misses its target.
At ``--risk 1e-2`` no window of the car's can meet its objective (about 840
readings in 3 s, at most two failed: P(more) 0.99), so its
finite-memory estimates are audited at ``--risk 1e-4``, the study's, where
they are reported.

Not in CI (minutes). Run: ``python bench/bench_coverage_models.py [--runs 20]
[--duration 60] [--jobs 2] [--models railway,vessel,car,unicycle]
[--laws uniform,gaussian,skew] [--risk 1e-2]``; exit status 1 when a target is
missed.
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
from pathlib import Path

from _common import cpu_with_children, timed

ROOT = Path(__file__).resolve().parents[1]
TUTORIAL = ROOT / "docs" / "your-own-vehicle.md"


def tutorial_model(folder: Path) -> Path:
    """The tutorial's ``unicycle.py``, written into ``folder``."""
    text = TUTORIAL.read_text(encoding="utf-8")
    body = re.search(r"^```python file=unicycle.py\n(.*?)^```", text, re.S | re.M).group(1)
    path = folder / "unicycle.py"
    path.write_text(body, encoding="utf-8")
    return path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--risk", type=float, default=1e-2)
    parser.add_argument("--models", default="railway,vessel,car,unicycle")
    parser.add_argument("--laws", default="uniform,gaussian,skew")
    args = parser.parse_args()

    from cdci_gen.builtin import model_names
    from cdci_gen.coverage import Campaign, run_campaign

    folder = Path(tempfile.mkdtemp(prefix="cdci-bench-coverage-"))
    models = []
    for name in args.models.split(","):
        if name == "unicycle":
            models.append(("unicycle", str(tutorial_model(folder))))
        elif name in model_names():
            models.append((name, name))
        else:
            print(f"{name}: not a built-in model here, skipped")
    missed = 0
    print(f"{args.runs} runs of {args.duration:g} s, risk {args.risk:g}, {args.jobs} job(s)")
    print(f"{'model':<10}{'law':<10}{'narrow':>7}  {'verdict':<12}{'worst ratio':<24}"
          f"{'windows':>8}  {'mode':<10}{'wall s':>8}{'cpu s':>8}  target")
    for name, model in models:
        for law in args.laws.split(","):
            for narrow in (1.0, 0.5):
                campaign = Campaign(model, runs=args.runs, law=law, risk=args.risk,
                                    duration=args.duration, narrow=narrow)
                timing = timed(lambda campaign=campaign: run_campaign(campaign, jobs=args.jobs),
                               cpu=cpu_with_children)
                report, wall, cpu = timing.result, timing.best, timing.best_cpu
                worst = max(report.quantities, key=lambda v: v.ratio)
                # share of the states' instants reported from a finite-memory window
                states = {v.name for v in report.quantities} - set(
                    report.campaign.setup().scenario.measured_derived)
                windows = sum(c.instants for (q, e), c in report.tally.expressions.items()
                              if q in states and e.startswith("horizon"))
                total = sum(report.tally.quantities[q].instants for q in states)
                stopped = len(report.tally.conditions)
                # runs stopped by a condition (diverged) audit nothing after it
                hit = report.met == (narrow == 1.0) and not stopped
                missed += not hit
                mode = "lockstep" if campaign.lockstep else "one by one"
                print(f"{name:<10}{law:<10}{narrow:>7g}  "
                      f"{'met' if report.met else 'overclaimed':<12}"
                      f"{f'{worst.name} {worst.misses}/{worst.expected:.1f}':<24}"
                      f"{100 * windows / max(total, 1):>7.0f}%  {mode:<10}{wall:>8.1f}{cpu:>8.1f}"
                      f"  {'ok' if hit else 'MISSED'}"
                      + (f" ({stopped} run(s) stopped: {report.tally.conditions[0][1]} at "
                         f"{report.tally.conditions[0][2]:g} s)" if stopped else ""))
                sys.stdout.flush()
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
