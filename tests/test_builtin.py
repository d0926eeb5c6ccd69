"""Built-in models: found through the package, by name or by path, from any folder."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
import railway_log_writer as writer

from cdci_gen import builtin
from cdci_gen.cli import main
from cdci_gen.emit.locate import find_predictor
from cdci_gen.errors import InputFileError
from cdci_gen.model import load_model_file

ROOT = Path(__file__).resolve().parents[1]
MODEL_FILES = sorted(p.stem for p in (ROOT / "models").glob("*.py") if not p.name.startswith("_"))


def test_every_model_file_of_models_is_a_built_in_model():
    assert builtin.model_names() == tuple(MODEL_FILES)
    assert {"railway", "vessel"} <= set(builtin.model_names())


@pytest.mark.parametrize("name", MODEL_FILES)
def test_a_built_in_model_has_its_file_and_committed_predictor(name):
    assert builtin.model_file(name).read_bytes() == (ROOT / "models" / f"{name}.py").read_bytes()
    assert builtin.predictor_file(name).read_bytes() == (
        ROOT / "generated" / f"{name}.py"
    ).read_bytes()
    assert builtin.builtin_name(builtin.model_file(name)) == name


def test_an_unknown_name_lists_the_built_in_models():
    with pytest.raises(InputFileError, match=r"built-in: .*\brailway, .*\bvessel\b"):
        builtin.model_file("tram")
    with pytest.raises(InputFileError, match="no such model file, nor a built-in model"):
        builtin.resolve_model_file("tram")


@pytest.mark.parametrize(
    ("typed", "expected"),
    [
        ("railway", lambda: builtin.model_file("railway")),
        ("railway.py", lambda: Path("railway.py")),
        ("mine/railway", lambda: Path("mine/railway")),
    ],
    ids=["name", "py-suffix-is-a-path", "separator-is-a-path"],
)
def test_what_a_user_typed_is_a_path_or_a_built_in_name(typed, expected):
    assert builtin.resolve_model_file(typed) == expected()


def test_an_existing_file_named_like_a_built_in_model_is_that_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("railway").write_text("model = None\n")
    assert builtin.resolve_model_file("railway") == Path("railway")
    assert builtin.builtin_name(Path("railway")) is None


def test_a_copy_of_a_built_in_model_is_not_the_built_in_model(tmp_path):
    copy = tmp_path / "railway.py"
    copy.write_bytes(builtin.model_file("railway").read_bytes())
    assert builtin.builtin_name(copy) is None


def test_a_built_in_model_by_name_gets_its_committed_predictor(tmp_path, monkeypatch):
    monkeypatch.setenv("CDCI_GEN_CACHE", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    path = builtin.resolve_model_file("railway")
    notes = []
    found = find_predictor(path, load_model_file("railway")["model"], notify=notes.append)
    assert found == builtin.predictor_file("railway")
    assert notes == []


def test_observe_takes_a_built_in_model_by_name_from_any_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CDCI_GEN_CACHE", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    x, r = writer.track()
    Path("track.csv").write_text(
        "x,y\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(x, r, strict=True))
    )
    Path("data.csv").write_text(
        "time,channel,lower,upper,confidence\n0,Fj,210,210,1\n0,gps,-2,3,0.9999\n"
        "1,gps,-1,4,0.9999\n1,radar,0,1,0.9999\n"
        + "".join(f"1,acc{k},-0.1,0.1,0.9999\n" for k in (1, 2, 3))
    )
    status = main(["observe", "railway", "--measurements", "data.csv", "--table", "r=track.csv"])
    assert status == 0, capsys.readouterr().err
    with open("estimates.csv", newline="") as handle:
        assert {row["state"] for row in csv.DictReader(handle)} == {"p", "v", "alpha"}
    assert capsys.readouterr().err == ""
    assert not (tmp_path / "cache" / "generated").exists()


def test_models_lists_states_inputs_sensors_and_tables(capsys):
    assert main(["models"]) == 0
    printed = capsys.readouterr().out
    railway = printed.split("\n\n")[MODEL_FILES.index("railway")].splitlines()
    assert railway == [
        "railway",
        "  states:     p, v, alpha",
        "  inputs:     Fj",
        "  parameters: M, A, B, C, g",
        "  sensors:    gps -> p, radar -> v, acc1 -> acceleration, acc2 -> acceleration, "
        "acc3 -> acceleration",
        "  tables:     r(p)",
    ]
    assert [block.splitlines()[0] for block in printed.strip().split("\n\n")] == MODEL_FILES


def test_no_module_finds_models_by_a_path_relative_to_its_source():
    offenders = [
        str(path.relative_to(ROOT))
        for path in sorted((ROOT / "cdci_gen").rglob("*.py"))
        if path.name != "builtin.py"
        and "__file__" in (text := path.read_text(encoding="utf-8"))
        and ('"models"' in text or '"generated"' in text)
    ]
    assert offenders == [], "use cdci_gen.builtin (importlib.resources) instead"
