"""A generated module's bounds recorded as an instruction tape, without CasADi.

Building a CasADi SX graph costs ~20 us per scalar operation from Python:
over a minute for a 30-state model of ~1500 operations per rate, more than
compiling it. :func:`record_bounds` instead runs the module's ``bounds``
once with :class:`~cdci_gen.runtime.interval_ops.CasadiOps` whose CasADi
namespace is replaced by :class:`Recorder` (the same interval kernels, the
same sequence of primitive operations, ~1 us each), hash-conses equal
operations (CasADi's ``cse``), drops what no output needs and assigns work
slots by liveness. The tape has the layout of
:func:`cdci_gen.runtime.compiled.tape` (CasADi's op codes), run by the same
interpreter.

It is CasADi's graph without CasADi's algebraic simplifications (``x * 0``,
``x ** 3`` as ``x * x * x``): values agree with the SX path's to a few
ulps in general and exactly where no simplification applies, inside the
kernels' outward widening (both sound; the numpy kernels do no
simplification either).
"""

from __future__ import annotations

import struct
from types import ModuleType
from typing import Any

import numpy as np

from cdci_gen.runtime.interval_ops import CasadiOps

_UNARY = ("sin", "cos", "tan", "atan", "asin", "acos", "exp", "log", "sqrt", "fabs", "floor")


class Node:
    """A value of the recording: the index of the operation computing it."""

    __slots__ = ("index", "recorder")

    def __init__(self, recorder: Recorder, index: int) -> None:
        self.recorder = recorder
        self.index = index

    def _binary(self, op: str, other: Any, swap: bool = False) -> Node:
        r = self.recorder
        a, b = (r.value(other), self) if swap else (self, r.value(other))
        return r.binary(op, a, b)

    def __add__(self, o: Any) -> Node:
        return self._binary("OP_ADD", o)

    def __radd__(self, o: Any) -> Node:
        return self._binary("OP_ADD", o, True)

    def __sub__(self, o: Any) -> Node:
        return self._binary("OP_SUB", o)

    def __rsub__(self, o: Any) -> Node:
        return self._binary("OP_SUB", o, True)

    def __mul__(self, o: Any) -> Node:
        return self._binary("OP_MUL", o)

    def __rmul__(self, o: Any) -> Node:
        return self._binary("OP_MUL", o, True)

    def __truediv__(self, o: Any) -> Node:
        return self._binary("OP_DIV", o)

    def __rtruediv__(self, o: Any) -> Node:
        return self._binary("OP_DIV", o, True)

    def __pow__(self, o: Any) -> Node:
        return self._binary("OP_POW", o)

    def __rpow__(self, o: Any) -> Node:
        return self._binary("OP_POW", o, True)

    def __neg__(self) -> Node:
        return self.recorder.op("OP_NEG", self)

    def __lt__(self, o: Any) -> Node:
        return self._binary("OP_LT", o)

    def __le__(self, o: Any) -> Node:
        return self._binary("OP_LE", o)

    def __gt__(self, o: Any) -> Node:
        return self._binary("OP_LT", o, True)

    def __ge__(self, o: Any) -> Node:
        return self._binary("OP_LE", o, True)

    def __eq__(self, o: Any) -> Node:  # type: ignore[override]
        return self._binary("OP_EQ", o)

    def __ne__(self, o: Any) -> Node:  # type: ignore[override]
        return self._binary("OP_NE", o)

    __hash__ = None  # type: ignore[assignment]

    def __bool__(self) -> bool:
        raise TypeError("a recorded value has no truth value (as a CasADi SX)")


class Recorder:
    """The recording: a CasADi-like namespace whose operations append to a list.

    Operations are hash-consed: the same op on the same operands is one node.
    """

    def __init__(self) -> None:
        import casadi

        self._codes = {name: getattr(casadi, name) for name in _op_names()}
        self.ops: list[tuple[int, int, int]] = []  # (op code, a, b); a, b node indices or data
        self._known: dict[tuple[int, int, int], Node] = {}
        self.constants: list[float] = []
        for name in _UNARY:
            setattr(self, name, self._unary(f"OP_{name.upper()}"))

    # -- nodes ----------------------------------------------------------
    def _node(self, key: tuple[int, int, int]) -> Node:
        node = self._known.get(key)
        if node is None:
            node = Node(self, len(self.ops))
            self.ops.append(key)
            self._known[key] = node
        return node

    def op(self, name: str, a: Node, b: Node | None = None) -> Node:
        return self._node((self._codes[name], a.index, -1 if b is None else b.index))

    def constant_value(self, node: Node) -> float | None:
        """The value of a constant node, None for any other."""
        op, bits, marker = self.ops[node.index]
        if marker != -2:
            return None
        return struct.unpack("<d", struct.pack("<q", bits))[0]

    def binary(self, name: str, a: Node, b: Node) -> Node:
        """A binary operation with the simplifications CasADi's SX makes when
        an operand is a constant (so that the tape computes what CasADi's
        code computes): identities by 0 and 1, products by 0, integer
        powers by repeated products, ``x * x`` as a square, ``x ** 0.5`` as
        a square root."""
        ca, cb = self.constant_value(a), self.constant_value(b)
        if name == "OP_POW" and cb is not None:
            return self._power(a, cb, b)
        if name == "OP_MUL":
            if ca == 0.0 or cb == 0.0:
                return self.const(0.0)
            if ca == 1.0:
                return b
            if cb == 1.0:
                return a
            if ca == -1.0:
                return self.op("OP_NEG", b)
            if cb == -1.0:
                return self.op("OP_NEG", a)
            if a is b:
                return self.op("OP_SQ", a)
        elif name == "OP_ADD":
            if ca == 0.0:
                return b
            if cb == 0.0:
                return a
            if a is b:
                return self.op("OP_TWICE", a)
        elif name == "OP_SUB":
            if cb == 0.0:
                return a
            if ca == 0.0:
                return self.op("OP_NEG", b)
        elif name == "OP_DIV" and cb == 1.0:
            return a
        return self.op(name, a, b)

    def _power(self, x: Node, p: float, p_node: Node) -> Node:
        """``x ** p``, p a constant, as CasADi's SX expands it."""
        p = float(p)
        if p.is_integer():
            n = int(p)
            if n == 0:
                return self.const(1.0)
            if abs(n) > 100:
                return self.op("OP_CONSTPOW", x, self.const(float(n)))
            if n < 0:
                return self.binary("OP_DIV", self.const(1.0), self._power(x, -n, p_node))
            if n % 2 == 1:
                return self.binary("OP_MUL", x, self._power(x, n - 1, p_node))
            root = self._power(x, n // 2, p_node)
            return self.binary("OP_MUL", root, root)
        if p == 0.5:
            return self.op("OP_SQRT", x)
        return self.op("OP_CONSTPOW", x, p_node)

    def const(self, value: float) -> Node:
        value = float(value)
        bits = struct.unpack("<q", struct.pack("<d", value))[0]
        key = (self._codes["OP_CONST"], bits, -2)
        node = self._known.get(key)
        if node is None:
            self.constants.append(value)
            node = self._node(key)
        return node

    def input(self, arg: int, nz: int) -> Node:
        return self._node((self._codes["OP_INPUT"], arg, nz))

    def value(self, v: Any) -> Node:
        if isinstance(v, Node):
            return v
        if isinstance(v, bool | int | float | np.floating | np.integer):
            return self.const(float(v))
        raise TypeError(f"cannot record a value of type {type(v).__name__}")

    # -- the CasADi functions the interval kernels call ----------------------
    def SX(self, v: Any) -> Node:  # noqa: N802 (CasADi's name)
        return self.value(v)

    def _unary(self, name: str) -> Any:
        return lambda x: self.op(name, self.value(x))

    def fmin(self, a: Any, b: Any) -> Node:
        return self.op("OP_FMIN", self.value(a), self.value(b))

    def fmax(self, a: Any, b: Any) -> Node:
        return self.op("OP_FMAX", self.value(a), self.value(b))

    def atan2(self, a: Any, b: Any) -> Node:
        return self.op("OP_ATAN2", self.value(a), self.value(b))

    def logic_and(self, a: Any, b: Any) -> Node:
        return self.op("OP_AND", self.value(a), self.value(b))

    def logic_or(self, a: Any, b: Any) -> Node:
        return self.op("OP_OR", self.value(a), self.value(b))

    def logic_not(self, a: Any) -> Node:
        return self.op("OP_NOT", self.value(a))

    def if_else(self, c: Any, a: Any, b: Any) -> Node:
        """CasADi's (non short-circuit) if_else: ``(c ? a : 0) + (!c ? b : 0)``."""
        c = self.value(c)
        first = self.op("OP_IF_ELSE_ZERO", c, self.value(a))
        second = self.op("OP_IF_ELSE_ZERO", self.op("OP_NOT", c), self.value(b))
        return self.op("OP_ADD", first, second)


def _op_names() -> tuple[str, ...]:
    ops = ["OP_CONST", "OP_INPUT", "OP_OUTPUT", "OP_NEG", "OP_ADD", "OP_SUB", "OP_MUL"]
    ops += ["OP_DIV", "OP_POW", "OP_LT", "OP_LE", "OP_EQ", "OP_NE", "OP_FMIN", "OP_FMAX"]
    ops += ["OP_ATAN2", "OP_AND", "OP_OR", "OP_NOT", "OP_IF_ELSE_ZERO", "OP_SQ", "OP_TWICE"]
    ops += ["OP_CONSTPOW", "OP_SQRT"]
    return tuple(ops) + tuple(f"OP_{name.upper()}" for name in _UNARY)


def _recording_ops(recorder: Recorder) -> CasadiOps:
    """CasadiOps whose backend calls the recorder instead of CasADi.

    Raises AttributeError for an operation the recorder cannot record.
    """
    return CasadiOps(casadi=recorder)


def record_bounds(
    module: ModuleType, recorder: Recorder | None = None
) -> tuple[np.ndarray, np.ndarray, int]:
    """The tape of a generated module's bounds Function (layout of
    :func:`cdci_gen.runtime.compiled.bounds_function`), recorded by ``recorder``
    (a fresh :class:`Recorder` by default).

    Returns
    -------
    code : ndarray of int32, shape (L, 4)
        The instructions (see :func:`cdci_gen.runtime.compiled.tape`).
    constants : ndarray of float64
        The values of its ``OP_CONST`` rows.
    slots : int
        The work vector size it needs.

    Raises
    ------
    AttributeError, TypeError
        The bounds use something the recorder does not provide (the caller
        builds the CasADi Function instead).
    """
    recorder = Recorder() if recorder is None else recorder
    iv = _recording_ops(recorder)
    sizes = (len(module.STATES), len(module.INPUTS), len(module.PARAMETERS))
    box = [[recorder.input(arg, i) for i in range(sizes[arg // 2])] for arg in range(6)]
    tab: dict[str, tuple[Node, ...]] = {}
    for k, name in enumerate(module.TABLES):
        tab[name] = tuple(recorder.input(6, 8 * k + j) for j in range(4))
        tab[f"{name}.at"] = tuple(recorder.input(6, 8 * k + j) for j in range(4, 8))
    dlo, dhi = module.bounds(iv, *box, tab)
    flag = recorder.const(0.0)
    for token in iv.backend.flags:
        flag = recorder.logic_or(flag, token)
    outputs = [(0, i, recorder.value(v)) for i, v in enumerate(dlo)]
    outputs += [(1, i, recorder.value(v)) for i, v in enumerate(dhi)]
    outputs.append((2, 0, flag))
    return _schedule(recorder, outputs)


def _schedule(
    recorder: Recorder, outputs: list[tuple[int, int, Node]]
) -> tuple[np.ndarray, np.ndarray, int]:
    """Needed operations in order, work slots by liveness, outputs last."""
    codes = recorder._codes
    data_ops = {codes["OP_CONST"], codes["OP_INPUT"]}
    ops = recorder.ops
    needed = bytearray(len(ops))
    stack = [node.index for _, _, node in outputs]
    while stack:
        k = stack.pop()
        if needed[k]:
            continue
        needed[k] = 1
        op, a, b = ops[k]
        if op not in data_ops:
            stack.append(a)
            if b >= 0:
                stack.append(b)
    order = [k for k in range(len(ops)) if needed[k]]
    last = {}
    for position, k in enumerate(order):
        op, a, b = ops[k]
        if op not in data_ops:
            last[a] = position
            if b >= 0:
                last[b] = position
    end = len(order)
    for _, _, node in outputs:
        last[node.index] = end
    constant_index = {}
    for value in recorder.constants:
        bits = struct.unpack("<q", struct.pack("<d", value))[0]
        constant_index[bits] = len(constant_index)
    slot: dict[int, int] = {}
    free: list[int] = []
    slots = 0
    rows = []
    for position, k in enumerate(order):
        op, a, b = ops[k]
        if op in data_ops:
            operands = (constant_index[a], 0) if op == codes["OP_CONST"] else (a, b)
        else:
            operands = (slot[a], slot[b] if b >= 0 else 0)
            for used in {a, b} - {-1}:
                if last.get(used) == position:
                    free.append(slot.pop(used))
        if free:
            target = free.pop()
        else:
            target = slots
            slots += 1
        slot[k] = target
        rows.append((op, target, *operands))
    for arg, nz, node in outputs:
        rows.append((codes["OP_OUTPUT"], arg, slot[node.index], nz))
    code = np.array(rows, dtype=np.int32).reshape(-1, 4)
    constants = np.array(recorder.constants or [0.0], dtype=np.float64)
    return code, constants, max(slots, 1)


__all__ = ["Recorder", "record_bounds"]
