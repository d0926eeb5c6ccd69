"""The README's example runs as written, from any folder, and prints what its comments say.

Run as a script (``python tests/test_readme.py README.md``) it checks the
same against whatever ``cdci_gen`` the interpreter imports: ``.ci/run``
runs it from a temporary folder against the installed wheel.
"""

from __future__ import annotations

import contextlib
import io
import re
import sys
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks(readme: Path = README) -> list[str]:
    return re.findall(r"```python\n(.*?)```", readme.read_text(encoding="utf-8"), re.S)


def printed_and_promised(source: str, filename: str) -> tuple[list[str], list[str]]:
    """What the block prints, and what its ``print(...)  # comment`` lines promise."""
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(source, filename, "exec"), {})
    promised = [
        line.split("#", 1)[1].strip()
        for line in source.splitlines()
        if line.startswith("print(") and "#" in line
    ]
    return printed.getvalue().splitlines(), promised


def test_the_readme_has_a_python_example():
    assert python_blocks()


def test_the_readme_example_prints_what_its_comments_say_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    printed, promised = printed_and_promised(python_blocks()[0], str(README))
    assert printed == promised


if __name__ == "__main__":
    readme = Path(sys.argv[1])
    printed, promised = printed_and_promised(python_blocks(readme)[0], str(readme))
    if printed != promised:
        sys.exit(f"{readme}: the first Python example printed {printed}, its comments say "
                 f"{promised}")
    print(f"{readme}: the first Python example printed what its comments say")
