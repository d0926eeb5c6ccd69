"""The bound IR is a DAG: equal nodes are one object, and every walk visits a shared node once."""

from __future__ import annotations

import sympy as sp

from cdci_gen.analysis.ir import Const, Op, Var
from cdci_gen.analysis.strategies import context
from cdci_gen.analysis.strategies.base import natural
from cdci_gen.analysis.strategies.centered import _within

x = sp.Symbol("x")


def test_building_a_node_equal_to_a_live_one_returns_that_one():
    first = Op("add", (Var("x"), Const(1.0, 2.0)))
    again = Op("add", (Var("x"), Const(1.0, 2.0)))
    assert again is first
    assert Op("sub", (Var("x"), Const(1.0, 2.0))) is not first


def test_constants_that_print_differently_are_distinct_nodes():
    assert Const(-0.0, 0.0) is not Const(0.0, 0.0)
    assert repr(Const(-0.0, 0.0).lo) == "-0.0"


def test_a_deeply_shared_ir_is_rewritten_in_time_linear_in_its_distinct_nodes():
    node = Var("x")
    for _ in range(200):  # 2**200 nodes as a tree, 201 as a DAG
        node = Op("add", (node, node))
    replaced = _within(node, {"x": Var("y")})
    for _ in range(200):
        assert replaced.args[0] is replaced.args[1]
        replaced = replaced.args[0]
    assert replaced == Var("y")


def test_a_deeply_shared_expression_gets_its_natural_extension_in_linear_time():
    expr = x
    for _ in range(60):  # a tree of 2**60 leaves, a DAG of 121 nodes
        expr = sp.sin(expr) + sp.cos(expr)
    ctx = context({x: "x"}, {x: (sp.Symbol("x_lo"), sp.Symbol("x_hi"))}, {})
    node, _ = natural(expr, ctx)
    names = sorted(arg.name for arg in node.args)
    assert (node.name, names) == ("add", ["cos", "sin"])
    shared = node.args[0].args[0] is node.args[1].args[0]
    assert shared  # (a failure's repr would print the tree)
    assert ctx.free(expr) == [x]
