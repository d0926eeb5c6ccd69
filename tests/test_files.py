"""Outputs honour the umask and are refused early; inputs must be regular files."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from cdci_gen.emit import write_atomic
from cdci_gen.errors import InputFileError
from cdci_gen.files import check_output, file_mode, open_input
from cdci_gen.logs import write_estimates


@pytest.fixture(params=[0o022, 0o027, 0o077, 0o002], ids=["022", "027", "077", "002"])
def umask(request):
    old = os.umask(request.param)
    yield request.param
    os.umask(old)


def mode_of(path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_file_mode_is_what_open_gives(tmp_path, umask):
    with open(tmp_path / "plain", "w"):
        pass
    assert file_mode() == mode_of(tmp_path / "plain") == 0o666 & ~umask


@pytest.mark.parametrize(
    "write",
    [
        lambda path: write_estimates(path, [(0.0, "x", 1.0, 2.0, 1e-4, "gps", True)]),
        lambda path: write_atomic(path, "MODEL = 'x'\n"),
    ],
    ids=["estimates", "generated-module"],
)
def test_atomic_outputs_get_the_mode_the_umask_gives(tmp_path, umask, write):
    path = tmp_path / "out.file"
    write(path)
    assert mode_of(path) == 0o666 & ~umask
    assert [p.name for p in tmp_path.iterdir()] == ["out.file"]


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda tmp: tmp, "is a folder: give a file name"),
        (lambda tmp: tmp / "missing" / "e.csv", "its folder does not exist"),
    ],
    ids=["a-folder", "no-folder"],
)
def test_an_output_that_cannot_become_a_file_is_refused(tmp_path, make, message):
    with pytest.raises(InputFileError, match=message):
        check_output(make(tmp_path))


def test_write_atomic_refuses_a_file_as_its_folder_and_a_folder_as_its_file(tmp_path):
    (tmp_path / "afile").write_text("")
    with pytest.raises(InputFileError, match="is a file, not a folder"):
        write_atomic(tmp_path / "afile" / "m.py", "")
    (tmp_path / "m.py").mkdir()
    with pytest.raises(InputFileError, match="is a folder"):
        write_atomic(tmp_path / "m.py", "")


@pytest.mark.skipif(not os.path.isdir("/sys/kernel"), reason="needs a read-only /sys")
def test_write_atomic_reports_a_read_only_folder():
    with pytest.raises(InputFileError, match="cannot be written"):
        write_atomic(Path("/sys/kernel/cdci.py"), "")


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda tmp: (os.mkfifo(tmp / "f"), tmp / "f")[1], "is a FIFO, not a regular file"),
        (lambda tmp: "/dev/zero", "is a device or socket, not a regular file"),
        (lambda tmp: tmp, "is a directory, not a file"),
        (lambda tmp: tmp / "missing.csv", "no such file"),
    ],
    ids=["fifo", "device", "folder", "missing"],
)
def test_only_a_regular_file_is_opened(tmp_path, make, message):
    with pytest.raises(InputFileError, match=message):
        open_input(make(tmp_path))
