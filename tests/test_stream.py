"""A log streamed through the observer gives the batch run's estimates, bit for bit."""

from __future__ import annotations

from pathlib import Path

import pytest
import railway_log_writer as writer

from cdci_gen.cli import main
from cdci_gen.emit.locate import find_predictor
from cdci_gen.logs import estimate_rows, iter_measurements, read_table
from cdci_gen.model import load_model_file
from cdci_gen.observer import Observer, read_measurements, write_estimates
from cdci_gen.runtime import load_predictor

MODEL = Path(__file__).resolve().parents[1] / "models" / "railway.py"


@pytest.fixture(scope="module")
def railway(tmp_path_factory):
    folder = tmp_path_factory.mktemp("stream")
    run = writer.simulate(seed=5, duration=120)
    outlier = [(25.0, "gps", 400.0, 405.0, "0.9999") if (t, c) == (25.0, "gps") else
               (t, c, lo, hi, conf) for t, c, lo, hi, conf in run.rows]
    log, track = writer.write_files(run, folder)
    (folder / "outlier").mkdir()
    outlying, _ = writer.write_files(run, folder / "outlier", rows=outlier)
    namespace = load_model_file(MODEL)
    predictor = load_predictor(find_predictor(MODEL, namespace["model"]))
    return folder, namespace["scenario"], predictor, log, outlying, track


@pytest.mark.parametrize(
    ("log_name", "rule"),
    [("log", "aware"), ("log", "paper"), ("outlier", "intersection")],
    ids=["aware", "paper", "intersection-stops-at-the-outlier"],
)
def test_streamed_rows_are_the_batch_rows(railway, log_name, rule):
    folder, scenario, predictor, log, outlying, track = railway
    path = log if log_name == "log" else outlying
    scenario = scenario.with_correction(rule)

    def observer():
        return Observer(predictor, scenario, tables={"r": read_table(track, "r")},
                        source=str(path))

    batch = observer()
    result = batch.run(read_measurements(path, batch.channels))
    streaming = observer()
    rows = list(estimate_rows(streaming.states,
                             streaming.estimates(iter_measurements(path, streaming.channels))))
    assert rows == result.rows()
    assert streaming.condition == result.condition
    assert (result.condition is not None) == (rule == "intersection")


def test_observe_writes_the_batch_file_byte_for_byte(railway, tmp_path, monkeypatch):
    folder, scenario, predictor, log, _, track = railway
    batch = Observer(predictor, scenario, tables={"r": read_table(track, "r")}, source=str(log))
    result = batch.run(read_measurements(log, batch.channels))
    write_estimates(tmp_path / "batch.csv", result.rows())
    status = main(["observe", str(MODEL), "--measurements", str(log), "--table", f"r={track}",
                   "--out", str(tmp_path / "streamed.csv"), "--plot", str(tmp_path / "e.png")])
    assert status == 0
    assert (tmp_path / "streamed.csv").read_bytes() == (tmp_path / "batch.csv").read_bytes()
    assert (tmp_path / "e.png").read_bytes()[:4] == b"\x89PNG"
