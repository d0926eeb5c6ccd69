"""Nearest valid names for a misspelt one: the "did you mean" of every error message.

Used wherever a user's name is checked against a closed set (states,
channels, inputs, parameters, built-in models, strategies): the message
then lists the valid names and, when one is close (``difflib``'s ratio at
least :data:`CUTOFF`), suggests it.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

CUTOFF = 0.6
"""Least ``difflib.SequenceMatcher`` ratio of a suggestion ('omga' -> 'omega': 0.89)."""


def closest(name: str, valid: Iterable[str]) -> str | None:
    """The valid name nearest to ``name``, None when none is close enough.

    Nearness is ``difflib``'s ratio on the names in lower case (``tau_R``
    is as near ``tau_r`` as can be); a tie goes to the nearer in its case,
    then to the first given.
    """
    best, best_key = None, (CUTOFF, -1.0)
    for candidate in valid:
        key = (
            difflib.SequenceMatcher(None, name.lower(), candidate.lower()).ratio(),
            difflib.SequenceMatcher(None, name, candidate).ratio(),
        )
        if key[0] >= CUTOFF and key > best_key:
            best, best_key = candidate, key
    return best


def valid_names(name: str, valid: Iterable[str], kind: str) -> str:
    """``"did you mean 'omega'? states: x, omega"``, or only the list when nothing is close.

    Parameters
    ----------
    name : str
        What the user wrote.
    valid : iterable of str
        The names allowed there, listed in their given order.
    kind : str
        What they are, plural (``"states"``).
    """
    names = list(valid)
    listed = f"{kind}: {', '.join(names)}" if names else f"the model has no {kind}"
    near = closest(name, names)
    return f"did you mean '{near}'? {listed}" if near is not None else listed


def as_fraction(value: object) -> str:
    """``"; write 0.9999"`` for a probability written in percent (99.99), else ``""``.

    Parameters
    ----------
    value : number or str
        The confidence or objective as given; one in (1, 100] reads as a
        percentage and is suggested divided by 100, in exact decimal.
    """
    from decimal import Decimal, InvalidOperation

    try:
        number = Decimal(str(value).strip())
    except InvalidOperation:
        return ""
    if not number.is_finite() or not 1 < number <= 100:
        return ""
    fraction = (number / 100).normalize()
    return f"; write {fraction:f} (a probability, not a percentage)"
