"""Specification: no module of the package reads another's private names.

A private name (``_x``, not a dunder) belongs to the module that defines
it. Read from the source (``ast``): a module may import no private name of
another package module, and an attribute ``obj._x`` it reads or writes must
be one the module itself defines (a function, class or method of that name,
an attribute of ``self``/``cls`` or a variable it assigns, a keyword it
passes, a ``__slots__`` entry, a name it ``setattr``s). What it does not
define is some other module's, or a library's: the few libraries'
protocols the package follows are listed, with why. (A private name of a
library, ``from sympy... import _x``, is that library's business, not this
rule's.)
"""

from __future__ import annotations

import ast
from pathlib import Path

import cdci_gen

PACKAGE = Path(cdci_gen.__file__).parent

LIBRARY_PROTOCOLS = {
    "_replace", "_asdict", "_fields", "_make",  # typing.NamedTuple's public API
    "_print", "_module_format", "_module",  # sympy's printers: subclasses call and extend them
    "_getframe",  # sys._getframe, the stdlib's way to the caller's frame
}


_SETATTR = ("setattr", "object.__setattr__")


def _defined(tree: ast.AST) -> set[str]:
    """Every name a module defines: functions, classes, assignments, arguments, keywords."""
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            names.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            if isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
                names.add(node.attr)
        elif isinstance(node, ast.arg):
            names.add(node.arg)
        elif isinstance(node, ast.keyword) and node.arg:
            names.add(node.arg)
        elif isinstance(node, ast.Call) and ast.unparse(node.func) in _SETATTR:
            names |= {a.value for a in node.args if isinstance(a, ast.Constant)}
        elif isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "__slots__" for t in node.targets
        ):
            names |= {c.value for c in ast.walk(node.value) if isinstance(c, ast.Constant)}
    return names


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _ours(module: str | None) -> bool:
    return module is not None and module.split(".")[0] == "cdci_gen"


def foreign_private_names(source: str) -> list[str]:
    """The private names of other modules ``source`` uses, as ``"line: name"``."""
    tree = ast.parse(source)
    ours = _defined(tree) | LIBRARY_PROTOCOLS
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.level or _ours(node.module)):
            found += [f"{node.lineno}: import {a.name}" for a in node.names if _private(a.name)]
        elif isinstance(node, ast.Attribute) and _private(node.attr) and node.attr not in ours:
            found.append(f"{node.lineno}: {ast.unparse(node)}")
    return found


def test_the_reader_sees_a_foreign_private_read_an_import_and_a_write():
    source = (
        "from cdci_gen.observer.engine import _joined\n"
        "class A:\n"
        "    def __init__(self, other):\n"
        "        self._mine = 1\n"
        "        other._theirs = self._mine + other._also_theirs\n"
    )
    assert foreign_private_names(source) == [
        "1: import _joined", "5: other._theirs", "5: other._also_theirs",
    ]


def test_no_module_uses_another_modules_private_names():
    found = {
        str(path.relative_to(PACKAGE)): names
        for path in sorted(PACKAGE.rglob("*.py"))
        if (names := foreign_private_names(path.read_text(encoding="utf-8")))
    }
    assert found == {}
