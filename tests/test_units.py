"""Specification of the bounds compiled in units (runtime/units.py).

- every instruction of the tape is in exactly one unit, none in a unit
  larger than asked, the units called in the tape's order; a value read by
  a later unit passes through its work slot, values read in their own unit
  stay local;
- each branch-free selection or test gives exactly the value of the C
  expression it replaces (the interpreter's), signed zeros and NaN included.

That units propagate bit for bit as compiled code is in tests/test_compiled.py.
"""

from __future__ import annotations

import ctypes
import re
import struct
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from cdci_gen.runtime import compiled as cpath
from cdci_gen.runtime import load_predictor, units
from cdci_gen.runtime.tape import record_bounds

ROOT = Path(__file__).resolve().parents[1]
CODES = {name: getattr(ca, name) for name in cpath.TAPE_OPS}
needs_cc = pytest.mark.skipif(cpath.compiler() is None, reason="no C compiler")


def _vessel_tape():
    module = load_predictor(ROOT / "generated" / "vessel.py", compile=False)._module
    return record_bounds(module)


@pytest.mark.parametrize("unit_size, file_size", [(100, 1000), (700, 700), (10_000, 10_000)],
                         ids=["many-units", "a-unit-a-file", "one-unit"])
def test_the_units_hold_every_instruction_once_in_order(unit_size, file_size):
    code, constants, slots = _vessel_tape()
    split = units.split(code, constants, slots, cpath.TAPE_OPS, CODES, "/* prelude */\n",
                        unit_size=unit_size, file_size=file_size)
    assert sum(split.sizes) == code.shape[0] and max(split.sizes) <= unit_size
    assert len(split.files) == -(-len(split.sizes) // max(1, file_size // unit_size))
    assert all(f.startswith("/* prelude */\n") for f in split.files)
    lines = split.dispatcher.splitlines()
    calls = [line.strip() for line in lines if line.endswith("(arg, res, w);")]
    assert calls == [f"cdci_unit_{u}(arg, res, w);" for u in range(len(split.sizes))]
    text = "".join(split.files)
    values = np.count_nonzero(code[:, 0] != ca.OP_OUTPUT)
    assert len(re.findall(r"double a\d+ = ", text)) == values  # one local a value
    assert len(re.findall(r"w\[\d+\] = a\d+;", text)) == split.crossing
    if len(split.sizes) == 1:
        assert split.crossing == 0 and not re.search(r"w\[\d+\]", text)
    else:
        assert split.crossing > 0

SPECIAL = [0.0, -0.0, 1.0, -1.5, 2.0, 5e-324, -1e-310, np.inf, -np.inf, np.nan, -np.nan]


def _bits(x: float) -> bytes:
    return struct.pack("<d", x)


@needs_cc
def test_each_branch_free_form_is_the_c_expression_it_replaces(tmp_path):
    for name in cpath.C_FILES:
        (tmp_path / name).write_text(cpath.c_source(name))
    lines = [cpath.UNITS_PRELUDE]
    for name, form in units._BRANCH_FREE_OPS.items():
        expression = cpath.TAPE_OPS[name].removeprefix("*r = ").removesuffix(";")
        for label, body in (("free", form), ("ref", expression)):
            body = body.replace("X", "x").replace("Y", "y")
            lines.append(f"double {label}_{name}(double x, double y) {{ (void)y; return {body}; }}")
    source = tmp_path / "forms.c"
    source.write_text("\n".join(lines) + "\n")
    library = tmp_path / "forms.so"
    subprocess.run([cpath.compiler()[0], *cpath._UNIT_CFLAGS, "-shared", "-o", str(library),
                    str(source)], check=True, cwd=tmp_path)
    lib = ctypes.CDLL(str(library))
    for name in units._BRANCH_FREE_OPS:
        free, ref = getattr(lib, f"free_{name}"), getattr(lib, f"ref_{name}")
        for f in (free, ref):
            f.restype, f.argtypes = ctypes.c_double, [ctypes.c_double, ctypes.c_double]
        for x in SPECIAL:
            for y in SPECIAL:
                got, want = free(x, y), ref(x, y)
                assert _bits(got) == _bits(want) or (np.isnan(got) and np.isnan(want)), (
                    name, x, y, got, want,
                )
