"""Benchmark: ``cdci-gen observe`` on long logs, streamed, against the whole-log baseline.

A railway log of N readings (a train at a steady 40 m/s on a flat track,
the paper's five sensors every second with errors inside their windows,
confidence 1 - 1e-4) is run, each in its own process, through

- **streaming**: ``cdci-gen observe`` as it is (the log read a row at a
  time through the observer's push/flush, estimates written as they come);
- **baseline**: the whole-log path it replaced, in the same run
  (``read_measurements`` of the whole file, ``Observer.run``, then
  ``write_estimates`` of ``result.rows()``).

For each N it prints the wall time and the peak resident memory of each
process (``wait4``'s ``ru_maxrss``; a short warm-up run first builds the
compiled predictor, so that no compiler counts), the ratio of the peaks,
the time per reading, and whether the two estimates files are identical
byte for byte. Target: streaming under 200 MB at 10^6 readings, flat in N,
time linear.

Run: ``python bench/bench_streaming.py [--sizes 100000,1000000]``
"""

from __future__ import annotations

import argparse
import filecmp
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from _common import wall

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "railway.py"
TARGET_MB = 200.0
SPEED = 40.0  # m/s
# Fj balancing the resistance at 40 m/s on the flat (A + B v + C v^2, kN): dv/dt = 0.
FORCE = 4.82 + 0.23508 * SPEED + 0.013608 * SPEED**2
WINDOWS = {"gps": 2.5, "radar": 0.5, "acc1": 0.05, "acc2": 0.05, "acc3": 0.05}
BASELINE = """
import sys
from cdci_gen.emit.locate import find_predictor
from cdci_gen.model import load_model_file
from cdci_gen.observer import Observer, read_measurements, write_estimates
from cdci_gen.logs import read_table
from cdci_gen.runtime import load_predictor
model, log, track, out = sys.argv[1:]
namespace = load_model_file(model)
predictor = load_predictor(find_predictor(__import__("pathlib").Path(model), namespace["model"]))
observer = Observer(predictor, namespace["scenario"], tables={"r": read_table(track, "r")})
result = observer.run(read_measurements(log, observer.channels))
write_estimates(out, result.rows())
"""


def write_inputs(folder: Path, readings: int) -> tuple[Path, Path]:
    """A flat track and a log of ``readings`` sensor readings (plus one Fj row)."""
    seconds = -(-readings // len(WINDOWS))
    track = folder / "track.csv"
    track.write_text(f"x,y\n-1000.0,0.0\n{SPEED * seconds + 1000.0!r},0.0\n")
    rng = np.random.default_rng(0)
    t = np.arange(1, seconds + 1, dtype=float)
    truth = {"gps": SPEED * t, "radar": np.full_like(t, SPEED)}
    truth |= {name: np.zeros_like(t) for name in ("acc1", "acc2", "acc3")}
    columns = []
    for channel, w in WINDOWS.items():
        centre = truth[channel] + rng.uniform(-0.9 * w, 0.9 * w, t.size)
        columns.append((channel, (centre - w).tolist(), (centre + w).tolist()))
    log = folder / f"log-{readings}.csv"
    with log.open("w") as out:
        out.write("time,channel,lower,upper,confidence\n")
        out.write(f"0.0,Fj,{FORCE!r},{FORCE!r},1\n")
        out.write("0.0,gps,-2.5,2.5,0.9999\n0.0,radar,39.5,40.5,0.9999\n")
        written = 2
        for k, time_k in enumerate(t.tolist()):
            for channel, lower, upper in columns:
                if written >= readings:
                    break
                out.write(f"{time_k!r},{channel},{lower[k]!r},{upper[k]!r},0.9999\n")
                written += 1
    return log, track


def measure(command: list[str]) -> tuple[float, float]:
    """Wall time (s) and peak resident memory (MB) of one process."""
    start = wall()
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(process.pid, 0)
    elapsed = wall() - start
    process.returncode = os.waitstatus_to_exitcode(status)
    if process.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{process.stderr.read().decode()}")
    return elapsed, usage.ru_maxrss / 1024.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="100000,1000000",
                        help="readings per log, comma-separated (100000,1000000)")
    args = parser.parse_args()
    sizes = [int(size) for size in args.sizes.split(",")]
    env_python = sys.executable
    print(f"{'readings':>9}  {'stream s':>8}  {'stream MB':>9}  {'baseline s':>10}  "
          f"{'baseline MB':>11}  {'memory x':>8}  {'us/reading':>10}  identical")
    with tempfile.TemporaryDirectory(prefix="cdci-bench-") as name:
        folder = Path(name)
        # A first short run builds the compiled predictor if the cache lacks it: the
        # compiler is a child of the process measured and would count in its peak memory.
        log, track = write_inputs(folder, 100)
        measure([env_python, "-m", "cdci_gen", "observe", str(MODEL), "--measurements", str(log),
                 "--table", f"r={track}", "--out", str(folder / "warm-up.csv")])
        for size in sizes:
            log, track = write_inputs(folder, size)
            streamed, whole = folder / f"stream-{size}.csv", folder / f"whole-{size}.csv"
            stream_s, stream_mb = measure(
                [env_python, "-m", "cdci_gen", "observe", str(MODEL), "--measurements", str(log),
                 "--table", f"r={track}", "--out", str(streamed)]
            )
            base_s, base_mb = measure(
                [env_python, "-c", BASELINE, str(MODEL), str(log), str(track), str(whole)]
            )
            same = filecmp.cmp(streamed, whole, shallow=False)
            print(f"{size:>9}  {stream_s:>8.1f}  {stream_mb:>9.0f}  {base_s:>10.1f}  "
                  f"{base_mb:>11.0f}  {base_mb / stream_mb:>8.1f}  "
                  f"{1e6 * stream_s / size:>10.1f}  {'yes' if same else 'NO'}")
            for path in (log, streamed, whole):
                path.unlink()
    print(f"target: streaming under {TARGET_MB:.0f} MB at 10^6 readings, flat in the log's "
          "length; estimates identical to the whole-log path")


if __name__ == "__main__":
    main()
