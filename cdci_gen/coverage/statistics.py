"""Tallies of a coverage campaign and the test of each claim.

For every scored quantity (a state or a derived quantity) a campaign counts
the *instants* with an interval, the *misses* (the truth outside it) and the
*expected* misses, the sum of the risks claimed at those instants. Under
the claims, each instant's miss is an event of probability at most its
claimed risk, so the number of misses is at most (in the stochastic order of
a sum of Bernoulli variables) a Poisson-binomial variable of mean
``expected``; the test is the one-sided Poisson tail

    p = P(Poisson(expected) >= misses),

the limit of the Poisson-binomial for small risks, whose upper tail beyond
its mean the Poisson's bounds (Hoeffding 1956), so a small ``p`` is evidence
that the claims are too high (overclaimed). Misses of one run at successive instants are not
independent (a failed prediction carries over); the test treats them as if
they were, which makes it too eager on clustered misses: a verdict
"overclaimed" at a ``p`` near the significance deserves a second campaign.
For the miss rate itself, the Clopper-Pearson interval (binomial in the
instants) is given.

Tallies add: a campaign split into chunks (processes, a Dask cluster) sums
its chunks' tallies in chunk order, so any split gives the same totals.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import beta, poisson

SIGNIFICANCE = 1e-3
"""Default significance of the overclaim test."""

RISK_BINS_PER_DECADE = 4
"""The reliability plot groups instants by claimed risk, this many bins a decade."""


@dataclass
class Count:
    """Instants, misses and expected misses (the sum of claimed risks) of one group."""

    instants: int = 0
    misses: int = 0
    expected: float = 0.0

    def add(self, other: Count) -> None:
        self.instants += other.instants
        self.misses += other.misses
        self.expected += other.expected

    def as_dict(self) -> dict[str, float]:
        return {"instants": self.instants, "misses": self.misses, "expected": self.expected}


def risk_bin(risk: float | np.ndarray) -> np.ndarray:
    """The reliability bin of claimed risks: ``floor(RISK_BINS_PER_DECADE * log10 risk)``."""
    r = np.maximum(np.asarray(risk, dtype=float), 1e-300)
    return np.floor(RISK_BINS_PER_DECADE * np.log10(r)).astype(np.int64)


@dataclass
class Tally:
    """Counts per quantity, per (quantity, expression) and per (quantity, risk bin).

    Attributes
    ----------
    runs : int
        Runs tallied.
    quantities : dict of str to Count
    expressions : dict of (str, str) to Count
    bins : dict of (str, int) to Count
    detached : int
        Runs that left the lockstep and were rerun alone.
    conditions : list of (int, str, float)
        ``(run, kind, time)`` of every run a result condition stopped.
    restarts : list of (int, float, float)
        ``(run, divergence time, restart time)`` of every divergence a run
        recovered from (docs/observer.md, "Faults"; the instants in between
        have no estimate, the others are scored).
    """

    runs: int = 0
    quantities: dict[str, Count] = field(default_factory=dict)
    expressions: dict[tuple[str, str], Count] = field(default_factory=dict)
    bins: dict[tuple[str, int], Count] = field(default_factory=dict)
    detached: int = 0
    conditions: list[tuple[int, str, float]] = field(default_factory=list)
    restarts: list[tuple[int, float, float]] = field(default_factory=list)

    def add_group(
        self,
        quantity: str,
        miss: np.ndarray,
        risk: np.ndarray,
        labels: tuple[str, ...] | None = None,
        codes: np.ndarray | None = None,
    ) -> None:
        """Count instants of one quantity: ``miss`` and ``risk`` (same shape, or one risk
        for all), their expressions.

        ``labels[codes[k]]`` is instant ``k``'s expression (all ``labels[0]``
        when ``codes`` is None).
        """
        miss = np.asarray(miss, dtype=bool).reshape(-1)
        if not miss.size:
            return
        risk = np.asarray(risk, dtype=float)
        if risk.ndim == 0:  # one risk for every instant (a lockstep's instant)
            self._add_shared(quantity, miss, float(risk), labels, codes)
            return
        risk = np.broadcast_to(risk, miss.shape)
        self._count(self.quantities, quantity, miss.size, int(miss.sum()), float(risk.sum()))
        if labels is not None:
            if codes is None or len(labels) == 1:
                self._count(
                    self.expressions, (quantity, labels[0]), miss.size, int(miss.sum()),
                    float(risk.sum()),
                )
            else:
                codes = np.asarray(codes).reshape(-1)
                size = len(labels)
                n = np.bincount(codes, minlength=size)
                k = np.bincount(codes, weights=miss, minlength=size)
                e = np.bincount(codes, weights=risk, minlength=size)
                for c in np.flatnonzero(n).tolist():
                    self._count(
                        self.expressions, (quantity, labels[c]), int(n[c]), int(k[c]), float(e[c])
                    )
        bins = risk_bin(risk)
        first = bins.flat[0]
        if (bins == first).all():
            self._count(self.bins, (quantity, int(first)), miss.size, int(miss.sum()),
                        float(risk.sum()))
            return
        for b in np.unique(bins).tolist():
            at = bins == b
            self._count(self.bins, (quantity, int(b)), int(at.sum()), int(miss[at].sum()),
                        float(risk[at].sum()))

    def _add_shared(self, quantity: str, miss: np.ndarray, risk: float,
                    labels: tuple[str, ...] | None, codes: np.ndarray | None) -> None:
        """:meth:`add_group` with one risk for every instant: the same counts, the
        expected misses as ``risk`` times the instants (not a sum of copies)."""
        size, missed = miss.size, int(np.count_nonzero(miss))
        self._count(self.quantities, quantity, size, missed, risk * size)
        if labels is not None:
            if codes is None or len(labels) == 1:
                self._count(self.expressions, (quantity, labels[0]), size, missed, risk * size)
            else:
                codes = np.asarray(codes).reshape(-1)
                n = np.bincount(codes, minlength=len(labels))
                k = np.bincount(codes[miss], minlength=len(labels)) if missed else n * 0
                for c in np.flatnonzero(n).tolist():
                    self._count(self.expressions, (quantity, labels[c]), int(n[c]), int(k[c]),
                                risk * int(n[c]))
        self._count(self.bins, (quantity, int(risk_bin(risk))), size, missed, risk * size)

    @staticmethod
    def _count(table: dict, key, instants: int, misses: int, expected: float) -> None:
        count = table.get(key)
        if count is None:
            table[key] = Count(instants, misses, expected)
        else:
            count.instants += instants
            count.misses += misses
            count.expected += expected

    def merge(self, other: Tally) -> None:
        """Add another tally into this one."""
        self.runs += other.runs
        self.detached += other.detached
        self.conditions.extend(other.conditions)
        self.restarts.extend(other.restarts)
        for mine, theirs in (
            (self.quantities, other.quantities),
            (self.expressions, other.expressions),
            (self.bins, other.bins),
        ):
            for key, count in theirs.items():
                if key in mine:
                    mine[key].add(count)
                else:
                    mine[key] = Count(count.instants, count.misses, count.expected)

    @classmethod
    def total(cls, parts: Iterable[Tally]) -> Tally:
        """The sum of tallies, in the order given."""
        out = cls()
        for part in parts:
            out.merge(part)
        return out


@dataclass(frozen=True)
class Verdict:
    """The test of one group's claims.

    Attributes
    ----------
    name : str
    instants, misses : int
    expected : float
        Sum of the claimed risks.
    ratio : float
        ``misses / expected`` (delivered over claimed; inf for misses with
        nothing expected, NaN for neither).
    p_value : float
        ``P(Poisson(expected) >= misses)``.
    rate_low, rate_high : float
        Clopper-Pearson interval of the miss rate per instant, at
        ``1 - significance``.
    overclaimed : bool
        ``p_value < significance``.
    """

    name: str
    instants: int
    misses: int
    expected: float
    ratio: float
    p_value: float
    rate_low: float
    rate_high: float
    overclaimed: bool

    @property
    def claimed_rate(self) -> float:
        """Mean claimed risk per instant."""
        return self.expected / self.instants if self.instants else math.nan

    @property
    def rate(self) -> float:
        """Delivered miss rate per instant."""
        return self.misses / self.instants if self.instants else math.nan

    @property
    def label(self) -> str:
        """``met`` or ``overclaimed (p = ...)``."""
        return f"overclaimed (p = {self.p_value:.2g})" if self.overclaimed else "met"

    def as_dict(self) -> dict[str, object]:
        """JSON-ready (a ratio without expected misses is null: JSON has no inf or NaN)."""
        return {
            "instants": self.instants,
            "misses": self.misses,
            "expected": self.expected,
            "ratio": self.ratio if math.isfinite(self.ratio) else None,
            "p_value": self.p_value,
            "claimed_rate": self.claimed_rate,
            "rate": self.rate,
            "rate_interval": [self.rate_low, self.rate_high],
            "verdict": "overclaimed" if self.overclaimed else "met",
        }


def test_claims(name: str, count: Count, significance: float = SIGNIFICANCE) -> Verdict:
    """The one-sided test of the claims of one group (see the module docstring)."""
    k, n, e = count.misses, count.instants, count.expected
    p_value = 1.0 if k == 0 else float(poisson.sf(k - 1, e)) if e > 0 else 0.0
    if e > 0:
        ratio = k / e
    else:
        ratio = math.inf if k else math.nan
    low, high = clopper_pearson(k, n, significance)
    return Verdict(name, n, k, e, ratio, p_value, low, high, p_value < significance)


test_claims.__test__ = False  # not a pytest test


def clopper_pearson(misses: int, instants: int, significance: float) -> tuple[float, float]:
    """The two-sided Clopper-Pearson interval of a miss rate at ``1 - significance``."""
    if instants == 0:
        return math.nan, math.nan
    half = significance / 2.0
    low = 0.0 if misses == 0 else float(beta.ppf(half, misses, instants - misses + 1))
    high = 1.0 if misses == instants else float(beta.isf(half, misses + 1, instants - misses))
    return low, high


def claim_band(expected: float, instants: int, significance: float) -> float:
    """The largest miss rate the claims allow (the ``1 - significance`` Poisson quantile)."""
    if instants == 0:
        return math.nan
    return float(poisson.isf(significance, expected)) / instants


def runs_needed(risk: float, ratio: float = 2.0, significance: float = SIGNIFICANCE,
                power: float = 0.9, instants_per_run: int = 601) -> int:
    """Runs for an overclaim by ``ratio`` at claimed ``risk`` to be detected with ``power``.

    The campaign must expect enough misses ``m = risk * instants`` that
    ``Poisson(ratio * m)`` exceeds the ``1 - significance`` quantile of
    ``Poisson(m)`` with probability ``power``.
    """
    low, high = 1e-9, 1e9
    for _ in range(200):
        mid = math.sqrt(low * high)
        threshold = poisson.isf(significance, mid)
        if poisson.sf(threshold, ratio * mid) >= power:
            high = mid
        else:
            low = mid
        if high / low < 1.0001:
            break
    return max(1, math.ceil(high / (risk * instants_per_run)))


def verdicts(
    groups: Mapping, significance: float = SIGNIFICANCE
) -> list[Verdict]:
    """:func:`test_claims` of every group, names joined by ' / ' for tuple keys."""
    out = []
    for key, count in groups.items():
        name = " / ".join(map(str, key)) if isinstance(key, tuple) else str(key)
        out.append(test_claims(name, count, significance))
    return out
