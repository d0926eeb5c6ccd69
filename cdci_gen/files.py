"""Files cdci-gen writes and reads: atomic outputs that honour the umask, safe inputs.

An output (estimates.csv, a plot, a generated predictor) is written to a
temporary file in its target folder and renamed over the target once
complete, so a failed run never leaves a half-written file. The temporary
file is created private (``tempfile.mkstemp``: mode 0600) and is given the
mode a plain ``open`` would have given it (0666 less the umask) before the
rename. An input must be a regular file: a FIFO without a writer would
block forever and a device such as ``/dev/zero`` never ends, so both are
refused before anything is read (the file is opened without blocking and
checked on its descriptor, so no other file can be swapped in between).
"""

from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path
from typing import IO

from cdci_gen.errors import InputFileError

__all__ = ["check_output", "file_mode", "open_input", "temporary_beside"]


def _umask() -> int:
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)  # no other way to read it: set and restore at once
    os.umask(mask)
    return mask


def file_mode() -> int:
    """The mode ``open(path, "w")`` would give a new file now: 0666 less the umask."""
    return 0o666 & ~_umask()


def temporary_beside(path: Path) -> tuple[int, str]:
    """A temporary file in ``path``'s folder, mode :func:`file_mode`: (descriptor, name).

    Raises
    ------
    OSError
        The folder is missing or cannot be written.
    """
    folder = path.parent if str(path.parent) else Path(".")
    handle, name = tempfile.mkstemp(dir=folder, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(handle, file_mode())
    except BaseException:
        os.close(handle)
        Path(name).unlink(missing_ok=True)
        raise
    return handle, name


def write_png(figure, path: str | os.PathLike[str], dpi: int = 110) -> Path:
    """Save a matplotlib figure as a PNG at ``path``, replacing it only once complete.

    The figure is written to a temporary file beside ``path`` and renamed
    over it, so a failure leaves no half-written image. Returns the path.
    """
    path = Path(path)
    handle, temporary = temporary_beside(path)
    os.close(handle)
    try:
        figure.savefig(temporary, dpi=dpi, format="png")
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path


def check_output(path: str | os.PathLike[str]) -> Path:
    """Refuse, before any work, an output path that cannot become a file.

    Raises
    ------
    InputFileError
        The path is a folder, its folder does not exist or cannot be written.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise InputFileError(str(path), "is a folder: give a file name to write")
    if not folder.is_dir():
        raise InputFileError(str(path), "cannot be written: its folder does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputFileError(str(path), "cannot be written: its folder is not writable")
    return path


def output_folder(path: str | os.PathLike[str]) -> Path:
    """The folder ``path``, made with its parents if missing (a command's ``--out DIR``).

    Raises
    ------
    InputFileError
        When it cannot be made (a file in the way, no permission), naming it.
    """
    folder = Path(path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InputFileError(
            str(folder), f"cannot create the output folder: {error.strerror}"
        ) from None
    return folder


def open_input(path: Path, *, encoding: str = "utf-8-sig") -> IO[str]:
    """Open a regular file for reading text (newlines as they are, for ``csv``).

    Raises
    ------
    InputFileError
        The file is missing, a folder, not a regular file (a FIFO, a
        device, a socket) or cannot be read.
    """
    try:
        descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise InputFileError(str(path), "no such file") from None
    except IsADirectoryError:
        raise InputFileError(str(path), "is a directory, not a file") from None
    except OSError as error:
        raise InputFileError(str(path), f"cannot be read: {error.strerror}") from None
    try:
        mode = os.fstat(descriptor).st_mode
        if stat.S_ISDIR(mode):
            raise InputFileError(str(path), "is a directory, not a file")
        if not stat.S_ISREG(mode):
            kind = "a FIFO" if stat.S_ISFIFO(mode) else "a device or socket"
            raise InputFileError(str(path), f"is {kind}, not a regular file")
        os.set_blocking(descriptor, True)
        return open(descriptor, encoding=encoding, newline="")  # noqa: SIM115
    except BaseException:
        os.close(descriptor)
        raise
