"""Bound-derivation strategies, tried in order of preference (a registry).

The layout is scipy's ``integrate/_ivp``: :mod:`.base` holds the contract
(:class:`Strategy`, the :class:`Context` it is given, the :class:`Bound` it
returns), one module per strategy implements it, and :mod:`.registry` maps
names to strategies (``METHODS``), gives the default order of preference
(``ORDER``; ``collect`` and ``optimize`` are used only by name) and builds
a context over a chosen order (:func:`context`).

=============  ==========================  ==============================================
name           module                      bound
=============  ==========================  ==============================================
``monotone``   :mod:`.monotone`            ends substituted for symbols of proved sign
``extension``  :mod:`.extension`           natural extension where exact (rewritten forms)
``piecewise``  :mod:`.piecewise`           Piecewise decided per box, branch by branch
``analytic``   :mod:`.analytic`            vertices and critical points
``centered``   :mod:`.centered`            certified centered forms, compiled
``abs``        :mod:`.absolute`            ``|g|`` by the sign of ``g``, met with natural
``collect``    :mod:`.collect`             common factors collected, met with natural
``optimize``   :mod:`.optimize`            run-time branch-and-bound (not compilable)
``enclosure``  :mod:`.enclosure`           the natural enclosure, the sound last resort
=============  ==========================  ==============================================
"""

from cdci_gen.analysis.strategies.base import Bound, Context, Strategy, natural
from cdci_gen.analysis.strategies.registry import METHODS, ORDER, context, resolve_order

__all__ = [
    "METHODS",
    "ORDER",
    "Bound",
    "Context",
    "Strategy",
    "context",
    "natural",
    "resolve_order",
]
