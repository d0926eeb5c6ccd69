"""The predictor of a model file.

The committed ``generated/<name>.py`` beside the model's ``models/`` folder
when its header's sha256 matches the model file, else a module generated into
the cache (``$CDCI_GEN_CACHE`` or ``~/.cache/cdci-gen``, keyed by that
sha256). Used by ``cdci-gen observe`` and the studies alike.
"""

from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Callable
from pathlib import Path

from cdci_gen.model import Model

__all__ = ["cache_dir", "find_predictor"]

_DIGEST = re.compile(r"sha256 ([0-9a-f]{64})")


def cache_dir() -> Path:
    """Where predictors generated on the fly are kept."""
    root = os.environ.get("CDCI_GEN_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "cdci-gen"


def _header_digest(path: Path) -> str | None:
    try:
        with path.open(encoding="utf-8") as handle:
            head = "".join(handle.readline() for _ in range(8))
    except OSError:
        return None
    match = _DIGEST.search(head)
    return match.group(1) if match else None


def find_predictor(
    model_path: Path, model: Model, *, notify: Callable[[str], None] | None = None
) -> Path:
    """The generated predictor of a model file, generating it into the cache if needed.

    Parameters
    ----------
    model_path : pathlib.Path
        The model file.
    model : cdci_gen.Model
        The model it defines.
    notify : callable, optional
        Called with one line of text when the predictor has to be generated.

    Returns
    -------
    pathlib.Path
        ``generated/<name>.py`` beside the ``models/`` folder holding the
        model file when its header's sha256 is the model file's; otherwise a
        module generated into :func:`cache_dir` (keyed by that sha256).

    Raises
    ------
    cdci_gen.errors.InputFileError
        The cache folder cannot be written.
    """
    digest = hashlib.sha256(model_path.read_bytes()).hexdigest()
    committed = model_path.resolve().parent.parent / "generated" / f"{model.name}.py"
    if model_path.resolve().parent.name == "models" and _header_digest(committed) == digest:
        return committed
    cached = cache_dir() / "generated" / digest / f"{model.name}.py"
    if _header_digest(cached) == digest:
        return cached
    from cdci_gen.emit import generate

    if notify is not None:
        notify(f"no up-to-date generated predictor for {model_path}; generating {cached}")
    try:
        return generate(model, cached.parent, model_path=model_path)
    except OSError as error:
        from cdci_gen.errors import InputFileError

        raise InputFileError(
            str(cached.parent), f"cannot write the generated predictor: {error.strerror}"
        ) from None
