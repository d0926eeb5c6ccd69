"""Confidence bookkeeping: joint risks, and what a corrected interval depends on.

Every interval the observer holds comes with these facts:

- its *risk* ``r``: an upper bound of the probability that it misses the truth;
- its *support*: the set of base events (an initial component, a parameter,
  an input row, one sensor reading, or ``"past"`` for every reading before the
  current instant) its failure can depend on;
- its *fresh risk* ``q``: an upper bound of the probability that it misses
  even when everything in the past has failed, that is, the probability of
  an event made of the current instant's readings alone that contains its
  failure (1 when it leans on the past).

- its *events*: failure events (:class:`Event`, each with a key naming it,
  its risk and support) whose union contains its failure. Intervals share
  events: every component of one predicted box fails on the box's failure
  event, and an intersection fails when one of its operands does, so its
  events are all of theirs.

Two rules follow (docs/observer.md states and proves them):

- the joint risk of several intervals is the risk of the union of their
  distinct events (:func:`union_risk`; an event shared by several intervals
  counts once), the events grouped by overlapping support:
  within a group the dependent rule (eq. 11, risks add), across groups the
  independent rule (eq. 9, confidences multiply, Corollary 3.1);
- an interval may enter the independent algebra together with the current
  prediction with risk ``q``: its failure lies inside an event of fresh
  readings, independent of the prediction, of probability ``q``.

The support and fresh risk of a correction come from the failure functions of
the candidates the correction rule may select (the algebra's candidate table:
``a & b`` fails when either operand fails, ``a | b`` when both do), each a
truth table over the ``2**n`` miss patterns of the inputs (at most
:data:`MAX_EXACT_INPUTS` of them); the fixed union and intersection of any
number of inputs have closed forms.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Iterable, Sequence
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from cdci_gen.algebra import candidate_table, eligible_candidates
from cdci_gen.algebra.rules import pattern_probabilities

PAST = "past"
"""The support tag of everything observed before the current instant."""

LEANS_ON_PAST = 1.0
"""The fresh risk of an interval whose failure may lie in the past (docs/observer.md)."""

MAX_EXACT_INPUTS = 6
"""Above this many inputs the candidate truth tables are not evaluated and a
correction is taken to depend on all its inputs (sound, coarser)."""


class Event(NamedTuple):
    """A failure event, named so that intervals sharing it count it once.

    Attributes
    ----------
    key : hashable
        Names the event: equal keys are one event (of one risk).
    risk : float
        Upper bound of its probability, in [0, 1].
    support : frozenset of str
        The base events it depends on (events of disjoint supports are
        independent).
    covers : frozenset
        Keys of events it contains (a predicted box's failure event is the
        union of the events it was built from, so it contains a parameter's
        event): a union holding both counts only this one.
    """

    key: Hashable
    risk: float
    support: frozenset[str]
    covers: frozenset = frozenset()


def merge_events(groups: Iterable[Sequence[Event]]) -> tuple[Event, ...]:
    """The distinct events of several intervals, in first-seen order (the union of their lists)."""
    seen: set = set()
    out: list[Event] = []
    for events in groups:
        for event in events:
            if event.key not in seen:
                seen.add(event.key)
                out.append(event)
    return tuple(out)


def union_risk(events: Iterable[Event]) -> float:
    """Risk of the union of events: each distinct event counted once.

    Events are distinct by key; an event another one covers is left out (it
    lies inside it). The rest are grouped by overlapping support: within a
    group the union bound (risks add, eq. 11), across groups independence
    (eq. 9). Linear in the number of events times the number of groups.

    Returns
    -------
    float
        In [0, 1], never rounded to 0 when a risk is positive.
    """
    distinct: dict[Hashable, Event] = {}
    covered: set = set()
    for event in events:
        if event.key not in distinct:
            distinct[event.key] = event
            if event.covers:
                covered |= event.covers
    items = [
        [float(e.risk), e.support]
        for key, e in distinct.items()
        if e.risk > 0.0 and key not in covered
    ]
    return _grouped_risk(items)


def joint_risk(risks: Sequence[float], supports: Sequence[frozenset[str]]) -> float:
    """Risk that at least one of several intervals misses the truth.

    Intervals whose supports overlap (directly or through a chain) form a
    group whose risk is the sum of its members' risks (dependent rule,
    eq. 11); groups have disjoint supports, hence independent failures, and
    combine as ``1 - prod(1 - r_group)`` (eq. 9). (Intervals that share a
    failure event count it once through :func:`union_risk` of their events.)

    Parameters
    ----------
    risks : sequence of float
        Each interval's risk in [0, 1].
    supports : sequence of frozenset of str
        Each interval's support; an interval of risk 0 is certain and ignored.

    Returns
    -------
    float
        The joint risk, in [0, 1], never rounded to 0 when a risk is positive.
    """
    items = [[float(r), support] for r, support in zip(risks, supports, strict=True) if r > 0.0]
    return _grouped_risk(items)


def _grouped_risk(items: list[list]) -> float:
    """``[risk, support]`` items grouped by overlapping support: sums within, eq. 9 across."""
    if not items:
        return 0.0
    if len(items) == 1:
        risk = items[0][0]
        return 1.0 if risk > 1.0 else risk
    if len(items) == 2:  # the common case, as the loop below computes it
        (a, a_support), (b, b_support) = items
        if a_support.isdisjoint(b_support):
            return independent_risk([1.0 if a > 1.0 else a, 1.0 if b > 1.0 else b])
        both = b + a
        return independent_risk([1.0 if both > 1.0 else both])
    groups: list[list] = []
    for risk, support in items:
        if not groups:
            groups.append([risk, support])
            continue
        merged = [risk, support]
        kept = []
        for group in groups:
            if not group[1].isdisjoint(merged[1]):
                merged[0] += group[0]
                merged[1] = merged[1] | group[1]
            else:
                kept.append(group)
        kept.append(merged)
        groups = kept
    return independent_risk([1.0 if group[0] > 1.0 else group[0] for group in groups])


def independent_risk(risks: Iterable[float]) -> float:
    """``1 - prod(1 - r)`` computed without cancellation (eq. 9 in risk space)."""
    log_keep = 0.0
    largest = 0.0
    for risk in risks:
        if risk >= 1.0:
            return 1.0
        if risk > 0.0:
            log_keep += math.log1p(-risk)
            if risk > largest:
                largest = risk
    return max(-math.expm1(log_keep), largest)


def family_failure(
    risks: Sequence[float], objective: float, selection: str
) -> np.ndarray | None:
    """Failure truth table of "some candidate the rule may select fails".

    The family is the one ``best_combination`` chose from
    (:func:`cdci_gen.algebra.eligible_candidates`, the same computation):
    for ``selection="aware"`` the eligible family, for ``"paper"`` every
    candidate whose own risk reaches the objective, among which the paper's
    rule picks by width. Whichever member the data select, its failure lies
    inside the returned event.

    Parameters
    ----------
    risks : sequence of float
        The inputs' risks, as given to ``best_combination`` (independent).
    objective : float
        The integrity objective (a confidence).
    selection : {"aware", "paper"}
        The rule.

    Returns
    -------
    ndarray of bool, shape (2**n,), or None
        Indexed by miss pattern (bit ``j`` set: input ``j`` misses); None
        for more than :data:`MAX_EXACT_INPUTS` inputs (unknown).
    """
    n = len(risks)
    if n > MAX_EXACT_INPUTS:
        return None
    return _family_failure(tuple(float(r) for r in risks), float(objective), selection)


@lru_cache(maxsize=4096)
def _family_failure(risks: tuple[float, ...], objective: float, selection: str) -> np.ndarray:
    table = candidate_table(len(risks), "paper")
    members = np.asarray(eligible_candidates(risks, objective, selection=selection), dtype=np.intp)
    failure = table.fails[members].any(axis=0)
    failure.setflags(write=False)
    return failure


def essential_inputs(failure: np.ndarray | None, n: int) -> list[int]:
    """Indices of the inputs the failure event actually depends on (all when unknown)."""
    if failure is None:
        return list(range(n))
    patterns = np.arange(2**n)
    return [
        j for j in range(n)
        if bool(np.any(failure != failure[patterns ^ (1 << j)]))
    ]


def fresh_risk(failure: np.ndarray | None, fresh: Sequence[float]) -> float:
    """Probability of an event of current readings alone that contains the failure.

    ``failure``: the failure truth table (None: unknown, the answer is 1);
    ``fresh``: each input's fresh risk ``q`` (its failure lies in an event of
    current readings of that probability; :data:`LEANS_ON_PAST`, 1, for an
    input leaning on the past, which is then taken as failed).
    """
    if failure is None:
        return 1.0
    return min(1.0, float(failure @ pattern_probabilities([float(q) for q in fresh])))


@lru_cache(maxsize=8192)
def footprint(
    kind: str, risks: tuple[float, ...], objective: float, fresh: tuple[float, ...]
) -> tuple[tuple[int, ...], float]:
    """What a correction's failure depends on: its essential inputs and fresh risk.

    Parameters
    ----------
    kind : {"aware", "paper", "union", "intersection"}
        The family the reported interval was selected from: a search rule's
        (:func:`family_failure`), or the fixed union / intersection of all
        inputs.
    risks, objective
        As for :func:`family_failure` (`objective` unused for the fixed kinds).
    fresh
        As for :func:`fresh_risk`.

    Returns
    -------
    essential : tuple of int
        Indices of the inputs whose failure can make the result fail.
    fresh_risk : float
        See :func:`fresh_risk`.
    """
    n = len(risks)
    if kind == "union":  # fails only when every input does: the product
        return tuple(range(n)), product_risk(fresh)
    if kind == "intersection":  # fails when any input does: the union bound
        return tuple(range(n)), min(1.0, math.fsum(fresh))
    failure = family_failure(risks, objective, kind)
    return tuple(essential_inputs(failure, n)), fresh_risk(failure, fresh)


def product_risk(risks: Sequence[float]) -> float:
    """Risk that independent events all happen: the product, a positive one that
    underflows kept as the smallest float."""
    out = 1.0
    for risk in risks:
        out *= risk
    if out == 0.0 and all(r > 0.0 for r in risks):
        return math.ulp(0.0)
    return min(1.0, out)
