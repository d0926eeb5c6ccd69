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
    """The valid name nearest to ``name``, None when none is close enough."""
    matches = difflib.get_close_matches(name, list(valid), n=1, cutoff=CUTOFF)
    return matches[0] if matches else None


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
