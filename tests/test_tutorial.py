"""docs/your-own-vehicle.md runs as written, and its runner cannot pass a broken tutorial."""

from __future__ import annotations

from pathlib import Path

import pytest
from tutorial_runner import TutorialError, blocks, matches, run

TUTORIAL = Path(__file__).resolve().parents[1] / "docs" / "your-own-vehicle.md"


def test_the_tutorial_runs_from_nothing_to_estimates(tmp_path, monkeypatch):
    monkeypatch.setenv("CDCI_GEN_CACHE", str(tmp_path / "cache"))
    folder = tmp_path / "work"
    folder.mkdir()
    run(TUTORIAL, folder, say=lambda line: None)
    written = {path.name for path in folder.iterdir()}
    assert {"unicycle.py", "log.csv", "truth.csv", "estimates.csv", "estimates.png"} <= written
    assert (folder / "generated" / "unicycle.py").is_file()
    assert not (tmp_path / "cache" / "generated").exists(), "observe regenerated the predictor"


def test_the_tutorial_shows_every_kind_of_step():
    kinds = [(block.kind, "file" in block.attributes) for block in blocks(TUTORIAL.read_text())]
    assert ("python", True) in kinds and ("sh", False) in kinds and ("python", False) in kinds
    assert ("text", False) in kinds


@pytest.mark.parametrize(
    ("shown", "printed", "expected"),
    [
        ("a\nb\n", "a\nb\nc\n", True),
        ("a\n...\nd\n", "a\nb\nc\nd\n", True),
        ("a\nrow...\n", "a\nrow 1, 2\n", True),
        ("a\nd\n", "a\nb\nd\n", False),
        ("b\n", "a\nb\n", False),
        ("a\nz\n", "a\n", False),
    ],
    ids=["leading-lines", "ellipsis-skips", "prefix", "gap-without-ellipsis", "not-from-the-start",
         "missing-line"],
)
def test_shown_output_is_matched_line_by_line(shown, printed, expected):
    assert matches(shown, printed) is expected


@pytest.mark.parametrize(
    ("markdown", "message"),
    [
        ("```sh\nexit 3\n```\n", "exit status 3"),
        ("```sh\necho one\n```\n\n```text output\ntwo\n```\n", "output differs"),
        ("```console\n$ ls\n```\n", "neither run nor checked"),
        ("```text output\nx\n```\n", "follows no command"),
    ],
    ids=["failing-command", "wrong-output", "unrun-block", "output-of-nothing"],
)
def test_a_broken_tutorial_fails(tmp_path, markdown, message):
    document = tmp_path / "doc.md"
    document.write_text(markdown)
    with pytest.raises(TutorialError, match=message):
        run(document, tmp_path, say=lambda line: None)
