"""Where generation time goes: CPU seconds per pass, for ``cdci-gen generate --profile``.

A :class:`Profile` is made current with :func:`profiled`; code marks a pass
with ``with timed("name"):``, which costs two clock reads when a profile is
current and nothing else otherwise. Time is *self* time: a pass entered
inside another (a strategy bounding a sub-expression through the registry)
is charged to itself only, so the passes add up to the whole. Nothing
profiled changes what is generated.
"""

from __future__ import annotations

import contextvars
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field


@dataclass
class Profile:
    """CPU seconds (``time.process_time``) and entries per pass name, self time only."""

    seconds: dict = field(default_factory=dict)
    calls: dict = field(default_factory=dict)
    rates: dict = field(default_factory=dict)
    _stack: list = field(default_factory=list)

    def enter(self, name: str) -> None:
        now = time.process_time()
        if self._stack:
            self._charge(self._stack[-1][0], now - self._stack[-1][1])
        self._stack.append([name, now])
        self.calls[name] = self.calls.get(name, 0) + 1

    def leave(self) -> None:
        now = time.process_time()
        name, start = self._stack.pop()
        self._charge(name, now - start)
        if self._stack:
            self._stack[-1][1] = now

    def _charge(self, name: str, seconds: float) -> None:
        self.seconds[name] = self.seconds.get(name, 0.0) + seconds

    def table(self) -> list[str]:
        """Lines of a table: pass, CPU s, share of the total, entries; the costliest first."""
        total = sum(self.seconds.values()) or 1.0
        rows = sorted(self.seconds.items(), key=lambda item: (-item[1], item[0]))
        lines = [f"{'pass':44s} {'CPU s':>8s} {'share':>6s} {'entries':>8s}"]
        for name, seconds in rows:
            share = 100.0 * seconds / total
            lines.append(f"{name:44s} {seconds:8.2f} {share:5.1f}% {self.calls[name]:8d}")
        lines.append(f"{'total':44s} {sum(self.seconds.values()):8.2f}")
        if self.rates:
            lines.append(f"{'per rate (both sides, all passes)':44s} {'CPU s':>8s} {'share':>6s}")
            for name, seconds in sorted(self.rates.items(), key=lambda item: (-item[1], item[0])):
                lines.append(f"{name:44s} {seconds:8.2f} {100.0 * seconds / total:5.1f}%")
        return lines


_CURRENT: contextvars.ContextVar[Profile | None] = contextvars.ContextVar("profile", default=None)


@contextmanager
def profiled(profile: Profile) -> Iterator[Profile]:
    """Make ``profile`` the one :func:`timed` charges, for the ``with`` block."""
    token = _CURRENT.set(profile)
    try:
        yield profile
    finally:
        _CURRENT.reset(token)


@contextmanager
def rate(name: str) -> Iterator[None]:
    """Charge the block's CPU time, nested passes included, to the rate ``name``."""
    profile = _CURRENT.get()
    if profile is None:
        yield
        return
    start = time.process_time()
    try:
        yield
    finally:
        profile.rates[name] = profile.rates.get(name, 0.0) + time.process_time() - start


@contextmanager
def timed(name: str) -> Iterator[None]:
    """Charge the block's CPU time (its own, not its nested passes') to ``name``."""
    profile = _CURRENT.get()
    if profile is None:
        yield
        return
    profile.enter(name)
    try:
        yield
    finally:
        profile.leave()
