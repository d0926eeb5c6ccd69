"""The validated mode's compiled path: the Taylor-model step in C over a recorded tape.

Design (docs/architecture.md, ``propagate(..., validated=True)``): the generator emits
nothing new. The bounds of a generated module are recorded once as an
instruction tape (:mod:`cdci_gen.runtime.tape`: the interval kernels run on
recorded nodes), with one change: an ``if_else`` is recorded as a native
pair of instructions ``SELECT(c, a)``, ``ELSE(s, b)`` rather than CasADi's
``(c ? a : 0) + (!c ? b : 0)``, whose Taylor-model reading, where ``c`` is
undecided over a step, would be ``hull(a, 0) + hull(b, 0)`` instead of
``hull(a, b)``. One C library for every model (``runtime/c/cdci_taylor.c``,
package data, compiled once and cached like the predictors' libraries)
interprets the tape on Taylor models with the semantics of :mod:`cdci_gen.runtime.validated`
and runs the whole verified step (the Picard iterations, the remainder's
inflation and check, the tables of a state queried on models); the step
controller stays in :func:`cdci_gen.runtime.validated.validated_propagate`.

The instructions on held values only (constants, inputs, parameters and
tables of an input: :func:`hoist`) give the same constant model at every
evaluation of a box; they run once per box as the tape's prologue (most of
the kinematic bicycle's: its slip angle), the rest at every evaluation.

A model whose tape uses an operation the library does not take (none of
the built-in models does) runs on numpy Taylor models
(:mod:`cdci_gen.runtime.validated`). The library keeps no state between
calls but the evaluation counter of its tape (thread-local powers of h).
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import tempfile
import threading
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from cdci_gen.errors import GenerationError
from cdci_gen.runtime import compiled as cpath
from cdci_gen.runtime import tape as tape_module
from cdci_gen.runtime.tape import Node, Recorder

log = logging.getLogger(__name__)

#: The library's source, package data (cdci_gen/runtime/c/), and the headers it
#: includes (the inline roundings it shares with the propagate driver).
SOURCE = "cdci_taylor.c"
HEADERS = ("cdci_round.h",)
_CFLAGS = ("-O2", "-fPIC", "-ffp-contract=off")
#: The library's op codes, in the order of its ``enum`` (cdci_taylor.c).
OPS = (
    "CONST", "INPUT", "OUTPUT", "ADD", "SUB", "MUL", "DIV", "NEG", "SQ", "TWICE",
    "FABS", "FLOOR", "CEIL", "LT", "LE", "EQ", "NE", "NOT", "AND", "OR",
    "IF_ELSE_ZERO", "FMIN", "FMAX", "SIN", "COS", "TAN", "ATAN", "ATAN2", "EXP",
    "LOG", "SQRT", "CONSTPOW", "POW", "SELECT", "ELSE", "KEEP",
)
#: Ops whose second operand field is not a slot.
_UNARY = frozenset(OPS.index(name) for name in (
    "NEG", "SQ", "TWICE", "FABS", "FLOOR", "CEIL", "NOT", "SIN", "COS", "TAN", "ATAN", "EXP",
    "LOG", "SQRT",
))
#: Op codes of the recording for SELECT and ELSE (above CasADi's).
_SELECT, _ELSE = 1001, 1002
STATUS_OK, STATUS_FAIL, STATUS_TABLE = 0, 1, 2


class _SelectRecorder(Recorder):
    """A recording whose ``if_else`` is the native SELECT / ELSE pair.

    ``exact_reals``: the library holds every value as the real result of its
    operation (module docstring of cdci_taylor.c), so ``iv.padded`` records the
    value alone, not the generator's padding for floating-point rounding.
    """

    exact_reals = True

    def __init__(self) -> None:
        super().__init__()
        self._codes = {**self._codes, "OP_SELECT": _SELECT, "OP_ELSE": _ELSE}

    def if_else(self, c: Any, a: Any, b: Any) -> Node:
        then = self.op("OP_SELECT", self.value(c), self.value(a))
        return self.op("OP_ELSE", then, self.value(b))


class _Table(ctypes.Structure):
    _fields_ = [
        ("n", ctypes.c_longlong),
        ("x", ctypes.c_void_p),
        ("y", ctypes.c_void_p),
        ("kind", ctypes.c_longlong),
        ("index", ctypes.c_longlong),
        ("fixed", ctypes.c_void_p),
    ]


class _Tape(ctypes.Structure):
    _fields_ = [
        ("code", ctypes.c_void_p),
        ("length", ctypes.c_longlong),
        ("constants", ctypes.c_void_p),
        ("w", ctypes.c_void_p),
        ("sel", ctypes.c_void_p),
        ("n", ctypes.c_longlong),
        ("m", ctypes.c_longlong),
        ("q", ctypes.c_longlong),
        ("held", ctypes.c_void_p),
        ("dom_lo", ctypes.c_void_p),
        ("dom_hi", ctypes.c_void_p),
        ("tables", ctypes.c_void_p),
        ("n_tables", ctypes.c_longlong),
        ("tab", ctypes.c_void_p),
        ("e", ctypes.c_void_p),
        ("rates", ctypes.c_void_p),
        ("evaluations", ctypes.c_longlong),
        ("models", ctypes.c_void_p),
        ("image", ctypes.c_void_p),
        ("cand", ctypes.c_void_p),
        ("rr", ctypes.c_void_p),
        ("need", ctypes.c_void_p),
        ("vn", ctypes.c_void_p),
        ("vn_cap", ctypes.c_longlong),
        ("gen", ctypes.c_longlong),
        ("prologue", ctypes.c_longlong),
        ("ready", ctypes.c_longlong),
        ("pgen", ctypes.c_longlong),
        ("kink", ctypes.c_double),
        ("fw", ctypes.c_void_p),
        ("fsel", ctypes.c_void_p),
        ("guess_cold", ctypes.c_longlong),
        ("guess_warm", ctypes.c_longlong),
        ("guesses", ctypes.c_longlong),
        ("fready", ctypes.c_longlong),
        ("reads", ctypes.c_void_p),
        ("live", ctypes.c_void_p),
        ("dec", ctypes.c_void_p),
        ("planned", ctypes.c_longlong),
        ("executed", ctypes.c_longlong),
        ("flive", ctypes.c_void_p),
        ("fdec", ctypes.c_void_p),
        ("fplanned", ctypes.c_longlong),
        ("fexecuted", ctypes.c_longlong),
    ]


@cache
def library() -> Any | None:
    """The compiled Taylor-model library (built once, cached), or None without a
    compiler or when its build fails (one warning line: the numpy step is used)."""
    try:
        return _build()
    except (GenerationError, OSError) as err:
        log.warning("cdci-gen: the validated mode's C step is unavailable (%s); "
                    "it runs on numpy Taylor models", err)
        return None


def _build() -> Any | None:
    cc = cpath.compiler()
    if cc is None:
        return None
    source = cpath.c_source(SOURCE).encode()
    headers = {name: cpath.c_source(name).encode() for name in HEADERS}
    key = hashlib.sha256()
    for part in (source, *headers.values(), " ".join(_CFLAGS).encode(), cc[1].encode()):
        key.update(hashlib.sha256(part).digest())
    directory = cpath.cache_dir()
    lib_path = directory / f"cdci-taylor-{key.hexdigest()[:32]}.so"
    lib = cpath.load_verified(lib_path)
    if lib is None:
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=directory, prefix=f"tmp-build-{os.getpid()}-") as tmp:
            work = Path(tmp)
            (work / SOURCE).write_bytes(source)
            for name, text in headers.items():
                (work / name).write_bytes(text)
            command = [cc[0], *_CFLAGS, "-shared", "-o", "lib.so", SOURCE, "-lm"]
            cpath.run_compiler([[command]], work, cpath.build_timeout(),
                               "compiling the validated mode's Taylor models")
            cpath.publish(work / "lib.so", lib_path)
        lib = ctypes.CDLL(str(lib_path))
    lib.cdci_tm_step.restype = ctypes.c_int
    lib.cdci_tm_step.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double,
                                 ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int,
                                 ctypes.c_void_p]
    lib.cdci_tm_propagate.restype = ctypes.c_int
    lib.cdci_tm_propagate.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                                      ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                                      ctypes.c_longlong, ctypes.c_double, ctypes.c_int,
                                      ctypes.c_int, ctypes.c_void_p]
    if lib.cdci_tm_tape_size() != ctypes.sizeof(_Tape) or lib.cdci_tm_table_size() != ctypes.sizeof(
        _Table
    ):
        raise GenerationError("the Taylor-model library's structures do not match (a stale build)")
    return lib


def record(module: ModuleType) -> tuple[np.ndarray, np.ndarray, int] | None:
    """The bounds' tape in the library's op codes, or None where it cannot take them."""
    import casadi as ca

    try:
        code, constants, slots = tape_module.record_bounds(module, _SelectRecorder())
    except (AttributeError, TypeError):
        return None
    mapping = {_SELECT: OPS.index("SELECT"), _ELSE: OPS.index("ELSE")}
    for k, name in enumerate(OPS):
        op = getattr(ca, f"OP_{name}", None)
        if op is not None:
            mapping[op] = k
    ops = code[:, 0]
    if not np.isin(ops, list(mapping)).all():
        return None
    code = code.copy()
    code[:, 0] = [mapping[int(o)] for o in ops]
    return np.ascontiguousarray(code, dtype=np.int32), constants, slots


def hoist(code: np.ndarray, slots: int, kinds: tuple[str, ...]) -> tuple[np.ndarray, int, int]:
    """The tape with the instructions on held values first, as a prologue.

    An instruction whose operands are all constants, inputs, parameters or
    tables of an input (``kinds[k] == "input"``) computes the same constant
    model at every evaluation of a box (its value does not depend on the
    step nor on the states): the C library runs it once per box. The
    prologue is those instructions in their order, on their slots; a value of
    it that a later instruction reads is copied (``KEEP``) to a slot of its
    own, beyond ``slots``, which the remaining instructions (in their order)
    read instead. Returns ``(code, prologue_length, slots)``.
    """
    const, inp, out = OPS.index("CONST"), OPS.index("INPUT"), OPS.index("OUTPUT")
    keep = OPS.index("KEEP")
    rows = code.tolist()
    held = [False] * len(rows)
    writer = [-1] * slots  # the row whose value each slot holds
    reads: list[tuple[int, ...]] = []
    for k, (op, slot, a, b) in enumerate(rows):
        if op == const:
            held[k], used = True, ()
        elif op == inp:
            held[k], used = a >= 2 and (a != 6 or kinds[b // 8] != "state"), ()
        else:
            used = (a,) if op in _UNARY or op == out else (a, b)
            held[k] = op != out and all(held[writer[u]] for u in used)
        reads.append(tuple(writer[u] for u in used))
        if op != out:
            writer[slot] = k
    own: dict[int, int] = {}  # a prologue row the rest reads: its own slot
    for k in range(len(rows)):
        if not held[k]:
            for w in reads[k]:
                if held[w] and w not in own:
                    own[w] = slots + len(own)
    prologue, rest = [], []
    for k, (op, slot, a, b) in enumerate(rows):
        if held[k]:
            prologue.append((op, slot, a, b))
            if k in own:
                prologue.append((keep, own[k], slot, 0))
            continue
        fields = [a, b]
        for position, w in enumerate(reads[k]):
            if held[w]:
                fields[position] = own[w]
        rest.append((op, slot, *fields))
    out_code = np.array(prologue + rest, dtype=np.int32).reshape(-1, 4)
    return np.ascontiguousarray(out_code), len(prologue), slots + len(own)


def reads(code: np.ndarray, prologue: int) -> np.ndarray:
    """Per row of ``code``, the rows whose values it reads: ``(L, 2)`` int32, -1 for
    none or a row of the prologue (whose values every evaluation has). A SELECT's
    first entry is its condition, its second the "then" side; an ELSE's first is its
    SELECT, its second the "else" side (the library's dead-branch plan reads them)."""
    const, inp, out = OPS.index("CONST"), OPS.index("INPUT"), OPS.index("OUTPUT")
    rows = code.tolist()
    writer: dict[int, int] = {}
    result = np.full((len(rows), 2), -1, dtype=np.int32)
    for k, (op, slot, a, b) in enumerate(rows):
        if op in (const, inp):
            used: tuple[int, ...] = ()
        elif op in _UNARY or op == out or op == OPS.index("KEEP"):
            used = (a,)
        else:
            used = (a, b)
        for position, u in enumerate(used):
            w = writer.get(u, -1)
            result[k, position] = w if w >= prologue else -1
        if op != out:
            writer[slot] = k
    return np.ascontiguousarray(result)


class TaylorStepper:
    """One model's verified Taylor-model step in C, for a box's held inputs and tables.

    Parameters
    ----------
    lib : ctypes.CDLL
        :func:`library`.
    recorded : tuple
        :func:`record` of the module.
    module : module
        The generated module.
    held : sequence of four (k,) arrays
        u_lo, u_hi, th_lo, th_hi.
    tables, table_args : sequences
        Prepared tables and their ``(kind, index)``; ``inputs`` the query
        values of the tables of an input (8 each, by table index).
    domain : (ndarray, ndarray)
        The state domain the rates clip to.
    """

    def __init__(self, lib: Any, recorded: tuple, module: ModuleType, held: list,
                 tables: list, table_args: list, inputs: dict, domain: tuple) -> None:
        code, constants, slots = recorded
        code, prologue, slots = hoist(code, slots, tuple(kind for kind, _ in table_args))
        n, m, q = len(module.STATES), len(module.INPUTS), len(module.PARAMETERS)
        self._lib = lib
        self.n = n
        slot_bytes = lib.cdci_tm_slot_size()
        keep = [code, constants]
        self._fixed: dict[int, np.ndarray] = {}  # the tables of an input: their 8 values
        self._w = ctypes.create_string_buffer(slot_bytes * slots)
        self._sel = np.zeros(slots, dtype=np.intc)
        self._held = np.ascontiguousarray(np.concatenate([np.asarray(h, float) for h in held]))
        self._dom = [np.array(d, dtype=float) for d in domain]
        self._tab = ctypes.create_string_buffer(slot_bytes * 8 * max(1, len(tables)))
        self._e = ctypes.create_string_buffer(slot_bytes * 2 * n)
        self._rates = ctypes.create_string_buffer(slot_bytes * 2 * n)
        self._tables = (_Table * max(1, len(tables)))()
        for k, (slot, table, (kind, index)) in enumerate(
            zip(self._tables, tables, table_args, strict=False)
        ):
            slot.n = table.n
            slot.x = table.x.ctypes.data
            slot.y = table.y.ctypes.data
            slot.kind = 0 if kind == "state" else 1
            slot.index = index
            if kind != "state":
                fixed = np.array(inputs[k], dtype=float)
                self._fixed[k] = fixed
                slot.fixed = fixed.ctypes.data
        self._keep = keep + list(tables)
        t = _Tape()
        t.code, t.length, t.constants = code.ctypes.data, code.shape[0], constants.ctypes.data
        t.w, t.sel = ctypes.addressof(self._w), self._sel.ctypes.data
        t.n, t.m, t.q = n, m, q
        t.held = self._held.ctypes.data
        t.dom_lo, t.dom_hi = self._dom[0].ctypes.data, self._dom[1].ctypes.data
        t.tables, t.n_tables = ctypes.addressof(self._tables), len(tables)
        t.tab, t.e, t.rates = (ctypes.addressof(b) for b in (self._tab, self._e, self._rates))
        t.evaluations = 0
        self._models = [ctypes.create_string_buffer(slot_bytes * 2 * n) for _ in range(3)]
        self._remainders = np.zeros((2, 2 * n))
        t.models, t.image, t.cand = (ctypes.addressof(b) for b in self._models)
        t.rr, t.need = (self._remainders[k].ctypes.data for k in range(2))
        # value numbering: at most one entry per instruction an evaluation, half full
        capacity = 1 << max(4, int(2 * code.shape[0]).bit_length())
        self._vn = ctypes.create_string_buffer(lib.cdci_tm_vn_entry_size() * 2 * capacity)
        t.vn, t.vn_cap, t.gen = ctypes.addressof(self._vn), capacity, 0
        t.prologue, t.ready, t.pgen = prologue, 0, 0
        # the guess's float slots and decisions (validated.GUESS_ITERATIONS)
        self._fw = ctypes.create_string_buffer(lib.cdci_tm_fp_size() * slots)
        self._fsel = np.zeros(slots, dtype=np.intc)
        t.fw, t.fsel = ctypes.addressof(self._fw), self._fsel.ctypes.data
        t.guess_cold, t.guess_warm, t.guesses, t.fready = 0, 0, 0, 0
        # the dead-branch plan (cdci_taylor.c, plan)
        self._reads = reads(code, prologue)
        self._live = np.zeros(code.shape[0], dtype=np.uint8)
        self._dec = np.full(code.shape[0], 2, dtype=np.uint8)
        t.reads, t.live, t.dec = (a.ctypes.data for a in (self._reads, self._live, self._dec))
        t.planned, t.executed = 0, 0
        self._flive = np.zeros(code.shape[0], dtype=np.uint8)
        self._fdec = np.zeros(code.shape[0], dtype=np.uint8)
        t.flive, t.fdec = self._flive.ctypes.data, self._fdec.ctypes.data
        t.fplanned, t.fexecuted = 0, 0
        self._tape = t
        self._y = np.empty(2 * n)
        self._ends = np.empty(4 * n)
        order = lib.cdci_tm_order()
        self._guess = np.zeros((2 * n, order + 1))
        self._poly = np.zeros((2 * n, order + 1))
        # the addresses once: numpy's .ctypes costs ~0.1 ms an access
        self._args = (ctypes.addressof(t), self._y.ctypes.data, self._ends.ctypes.data)
        self._io = (np.empty(2 * n), np.zeros(2, dtype=np.int64))  # propagate's y, counts
        self._io_addresses = tuple(a.ctypes.data for a in self._io)

    def rebind(self, held: list, inputs: dict, domain: tuple) -> None:
        """The same model and tables for another box: its held inputs and parameters,
        the values of its tables of an input, the domain (in place, counters reset)."""
        self._held[:] = [float(x) for part in held for x in part]
        for k, fixed in self._fixed.items():
            fixed[:] = inputs[k]
        self._dom[0][:] = domain[0]
        self._dom[1][:] = domain[1]
        self._tape.evaluations = self._tape.guesses = 0
        self._tape.ready = self._tape.fready = 0  # the prologues run again, on these values

    @property
    def evaluations(self) -> int:
        return int(self._tape.evaluations)

    @property
    def guesses(self) -> int:
        """Float evaluations of the tape (the guesses' Picard iterations)."""
        return int(self._tape.guesses)

    def propagate(self, y0: np.ndarray, t0: float, t1: float, rtol: float, atol: float,
                  max_steps: int, min_fraction: float, width_retries: int,
                  warm_iterations: int, guess_iterations: tuple[int, int] = (0, 0),
                  ) -> tuple[np.ndarray, int, int] | None:
        """The whole integration from t0 to t1 with the step controller in C (that of
        :func:`cdci_gen.runtime.validated.validated_propagate`, decision for decision):
        ``(y, accepted, rejected)``, or None where that controller would raise or hand a
        step to numpy (the caller then integrates step by step, counters reset).
        ``guess_iterations``: (cold, warm) float Picard iterations of each step's guess
        (``validated.GUESS_ITERATIONS``; 0: none)."""
        self._tape.guess_cold, self._tape.guess_warm = guess_iterations
        y, counts = self._io
        y[:] = y0
        counts[:] = 0
        status = self._lib.cdci_tm_propagate(self._args[0], float(t0), float(t1),
                                             self._io_addresses[0], float(rtol), float(atol),
                                             int(max_steps), float(min_fraction),
                                             int(width_retries), int(warm_iterations),
                                             self._io_addresses[1])
        if status != 0:
            self._tape.evaluations = 0
            return None
        return y.copy(), int(counts[0]), int(counts[1])

    def step(self, y0: np.ndarray, h: float, guess: np.ndarray | None = None,
             warm_iterations: int = 0, guess_iterations: tuple[int, int] = (0, 0),
             ) -> tuple[int, np.ndarray, np.ndarray, float]:
        """``(status, ends, poly, kink)``: ends (2n, 2) the enclosures at h of the lower
        and upper bounds' components, poly (2n, K + 1) the verified image's midpoint
        coefficients (both valid with status ``STATUS_OK``), kink the step's first kink
        (the time up to which a decision it could not take holds; inf: none);
        ``guess`` (2n, K + 1) a warm start of ``warm_iterations`` Picard iterations
        (None: cold), ``guess_iterations`` as for :meth:`propagate`."""
        self._tape.guess_cold, self._tape.guess_warm = guess_iterations
        self._y[:] = y0
        tape, y, ends = self._args
        start = None
        if guess is not None:
            self._guess[:] = guess
            start = self._guess.ctypes.data
        status = self._lib.cdci_tm_step(tape, y, float(h), ends, start, int(warm_iterations),
                                        self._poly.ctypes.data)
        return status, self._ends.reshape(2 * self.n, 2), self._poly.copy(), self._tape.kink


@cache
def _recorded(module: ModuleType) -> tuple | None:
    return record(module)


#: Per thread, the steppers of the last few (module, tables): an observer propagates
#: ~1200 boxes of one model and tables, whose buffers are then built once.
_STEPPERS = threading.local()
_KEPT = 8


def stepper(module: ModuleType, held: list, tables: list, table_args: list, inputs: dict,
            domain: tuple) -> TaylorStepper | None:
    """The C step for ``module``'s box, or None (no compiler, a failed build, an op
    the library lacks). One stepper per thread, model and tables, rebound to each box
    (a stepper is used by one propagation at a time: validated_propagate keeps none)."""
    lib = library()
    if lib is None:
        return None
    recorded = _recorded(module)
    if recorded is None:
        return None
    kept = getattr(_STEPPERS, "kept", None)
    if kept is None:
        kept = _STEPPERS.kept = {}
    key = (id(module), tuple(id(t) for t in tables), tuple(map(tuple, table_args)))
    found = kept.pop(key, None)
    if found is not None and found[0] is module:
        found[1].rebind(held, inputs, domain)
    else:
        found = (module, TaylorStepper(lib, recorded, module, held, tables, table_args,
                                       inputs, domain))
    kept[key] = found  # the most recent last
    while len(kept) > _KEPT:
        kept.pop(next(iter(kept)))
    return found[1]
