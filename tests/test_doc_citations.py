"""Specification: the project cites its own documents, and every citation resolves.

Code, tests, benchmarks, models and docs point readers to ``docs/NAME.md``
(and to a numbered section, ``docs/NAME.md §6``). Each such file must
exist and each cited section must be a heading of it (``## 6. …`` or
``## 6b. …``). Nothing cites the development notes users never see
(``PAPER-NOTES.md``, ``INTERFACE.md``): the user contract lives in
docs/reference.md, the paper's studies in the docs of each study.
"""

from __future__ import annotations

import re
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
CITING = [
    *sorted((ROOT / "cdci_gen").rglob("*.py")),
    *sorted((ROOT / "cdci_gen").rglob("*.c")),
    *sorted((ROOT / "cdci_gen").rglob("*.h")),
    *sorted((ROOT / "tests").rglob("*.py")),
    *sorted((ROOT / "bench").glob("*.py")),
    *sorted((ROOT / "models").glob("*.py")),
    *sorted(DOCS.glob("*.md")),
    ROOT / "README.md",
]
CITATION = re.compile(r"docs/([A-Za-z0-9_-]+\.md)(?:\s+§\s*([0-9]+[a-z]?))?")
UNSEEN = ("PAPER-NOTES", "INTERFACE.md")


@cache
def _citations() -> tuple[tuple[Path, int, str, str | None], ...]:
    found = []
    for path in CITING:
        if path == Path(__file__).resolve():
            continue
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
            for match in CITATION.finditer(line):
                found.append((path, number, match.group(1), match.group(2)))
    return tuple(found)


def _sections(document: Path) -> set[str]:
    heading = re.compile(r"^#+\s+([0-9]+[a-z]?)\.\s")
    return {
        match.group(1)
        for line in document.read_text(encoding="utf-8").splitlines()
        if (match := heading.match(line))
    }


def test_the_code_cites_documents():
    assert len(_citations()) > 100


@pytest.mark.parametrize("document", sorted({c[2] for c in _citations()}))
def test_every_cited_document_exists(document):
    citing = [f"{p.relative_to(ROOT)}:{n}" for p, n, d, _ in _citations() if d == document]
    assert (DOCS / document).is_file(), f"docs/{document}, cited by {citing[:5]}, is missing"


def test_every_cited_section_is_a_heading_of_its_document():
    wrong = [
        f"{path.relative_to(ROOT)}:{number}: docs/{document} §{section}"
        for path, number, document, section in _citations()
        if section is not None
        and (DOCS / document).is_file()
        and section not in _sections(DOCS / document)
    ]
    assert not wrong, "sections that are not headings: " + "; ".join(wrong)


def test_nothing_cites_the_notes_users_never_see():
    citing = [
        f"{path.relative_to(ROOT)}:{number}"
        for path in CITING
        if path != Path(__file__).resolve()
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1)
        if any(name in line for name in UNSEEN)
    ]
    assert not citing, f"cite the project's docs instead: {citing}"
