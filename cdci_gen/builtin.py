"""The built-in models and their committed predictors, wherever cdci-gen is installed.

The repository keeps its model files in ``models/`` and their generated
predictors in ``generated/``; the build maps these folders into the package
as ``cdci_gen.models`` and ``cdci_gen.generated`` (``setup.py``,
``package_dir``), so a wheel installed anywhere carries them, and they are
found here through :mod:`importlib.resources`, by package, not by a path.

One case has no installed mapping to ask: a source checkout imported
without its own install (``PYTHONPATH=checkout`` with no install, or with
another checkout's editable install in the environment, whose mapping points
at that other checkout). There the folders of the checkout that
``cdci_gen`` itself was imported from are used, so that the code and the
models of one checkout always go together.
"""

from __future__ import annotations

import atexit
import contextlib
import importlib.resources
from importlib.resources.abc import Traversable
from pathlib import Path

from cdci_gen.errors import InputFileError
from cdci_gen.suggest import valid_names

__all__ = ["builtin_name", "model_file", "model_names", "predictor_file", "resolve_model_file"]

_PACKAGES = {"models": "cdci_gen.models", "generated": "cdci_gen.generated"}
_SUFFIX = ".py"
_extracted = contextlib.ExitStack()
atexit.register(_extracted.close)


def _checkout_folder(kind: str) -> Path | None:
    """``models/`` or ``generated/`` of the source checkout holding this ``cdci_gen``, if any."""
    root = Path(__file__).resolve().parent.parent
    folder = root / kind
    if (root / "setup.py").is_file() and (folder / "__init__.py").is_file():
        return folder
    return None


def _folder(kind: str) -> Traversable:
    checkout = _checkout_folder(kind)
    if checkout is not None:
        return checkout
    return importlib.resources.files(_PACKAGES[kind])


def _real_path(resource: Traversable) -> Path:
    """A file-system path of a resource (extracted for the process when zipped)."""
    if isinstance(resource, Path):
        return resource
    return _extracted.enter_context(importlib.resources.as_file(resource))


def model_names() -> tuple[str, ...]:
    """The names of the built-in models (``railway``, ``vessel``, ...), sorted."""
    names = (
        entry.name.removesuffix(_SUFFIX)
        for entry in _folder("models").iterdir()
        if entry.name.endswith(_SUFFIX) and not entry.name.startswith("_") and entry.is_file()
    )
    return tuple(sorted(names))


def model_file(name: str) -> Path:
    """The model file of a built-in model.

    Raises
    ------
    cdci_gen.errors.InputFileError
        If there is no built-in model of that name (the message lists them).
    """
    if name not in model_names():
        raise InputFileError(
            name, f"no built-in model of that name ({valid_names(name, model_names(), 'built-in')})"
        )
    return _real_path(_folder("models") / f"{name}{_SUFFIX}")


def predictor_file(name: str) -> Path | None:
    """The committed generated predictor of a built-in model, None when it has none."""
    resource = _folder("generated") / f"{name}{_SUFFIX}"
    return _real_path(resource) if resource.is_file() else None


def builtin_name(path: str | Path) -> str | None:
    """The built-in model a model file is, None when it is not one of them."""
    path = Path(path)
    name = path.stem
    if path.suffix != _SUFFIX or name not in model_names():
        return None
    try:
        return name if path.resolve() == model_file(name).resolve() else None
    except OSError:
        return None


def resolve_model_file(spec: str | Path) -> Path:
    """A model file from what a user typed: a path, or the name of a built-in model.

    An existing file, or anything that looks like a path (a folder
    separator or a ``.py`` suffix), is a path; otherwise ``spec`` names a
    built-in model (``railway``).

    Raises
    ------
    cdci_gen.errors.InputFileError
        If ``spec`` is neither an existing path nor a built-in model's name.
    """
    text = str(spec)
    path = Path(text)
    if path.exists() or path.suffix == _SUFFIX or "/" in text or "\\" in text:
        return path
    if text in model_names():
        return model_file(text)
    raise InputFileError(
        text,
        "no such model file, nor a built-in model "
        f"({valid_names(text, model_names(), 'built-in')}; see cdci-gen models)",
    )
