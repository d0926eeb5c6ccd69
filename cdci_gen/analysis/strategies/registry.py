"""The registry of bound-derivation strategies and their default order of preference.

``ORDER`` is the order of preference: monotone elimination, exact interval
extension, Piecewise by the box, analytic candidates, certified centered
forms (compiled), absolute values decided by the box and met with the
natural extension, then the natural interval enclosure as the sound last
resort. The run-time branch-and-bound ``optimize`` stays available by name.
"""

from __future__ import annotations

from cdci_gen.analysis.budget import Allowance, Budget
from cdci_gen.analysis.strategies.absolute import AbsByBox
from cdci_gen.analysis.strategies.analytic import AnalyticCandidates
from cdci_gen.analysis.strategies.base import Context
from cdci_gen.analysis.strategies.centered import CenteredForm
from cdci_gen.analysis.strategies.collect import CollectedForm
from cdci_gen.analysis.strategies.enclosure import Enclosure
from cdci_gen.analysis.strategies.extension import ExactExtension
from cdci_gen.analysis.strategies.monotone import MonotoneElimination
from cdci_gen.analysis.strategies.optimize import CertifiedOptimization
from cdci_gen.analysis.strategies.piecewise import PiecewiseByBox
from cdci_gen.errors import GenerationError
from cdci_gen.suggest import valid_names

#: Registry of strategies by name (pass a name or a Strategy subclass).
METHODS = {
    cls.name: cls
    for cls in (
        MonotoneElimination,
        ExactExtension,
        PiecewiseByBox,
        AnalyticCandidates,
        CenteredForm,
        AbsByBox,
        CollectedForm,
        CertifiedOptimization,
        Enclosure,
    )
}
#: Default order of preference. The run-time branch-and-bound ``optimize``
#: (not compilable) is left out: ``centered`` is certified too, and compiles.
#: So is ``collect``: it narrows face ranges of rates written term by term,
#: but on the committed models it costs integration steps and gains no width
#: along a trajectory (docs/architecture.md).
ORDER = ("monotone", "extension", "piecewise", "analytic", "centered", "abs", "enclosure")


def resolve_order(methods: object = None) -> tuple[str, ...]:
    """The strategy names to try, in order: ``ORDER`` when ``methods`` is None.

    Parameters
    ----------
    methods : sequence of str, optional
        Registry names (keys of ``METHODS``), in order of preference; each at
        most once.

    Returns
    -------
    tuple of str
        The validated names.

    Raises
    ------
    GenerationError
        For an empty selection, a repeated name, a name not in the registry
        (the valid names are listed) or a value that is not a sequence of names.
    """
    if methods is None:
        return ORDER
    valid = ", ".join(ORDER)
    try:
        names = None if isinstance(methods, str) else tuple(methods)
    except TypeError:
        names = None
    if names is None or not all(isinstance(m, str) for m in names):
        raise GenerationError(
            f"methods must be a sequence of strategy names ({valid}), not {methods!r}"
        )
    if not names:
        raise GenerationError(f"methods: no strategy given (valid names: {valid})")
    for name in names:
        if name not in METHODS:
            every = [*ORDER, *(m for m in METHODS if m not in ORDER)]
            raise GenerationError(
                f"methods: unknown strategy {name!r} ({valid_names(name, every, 'valid names')})"
            )
        if names.count(name) > 1:
            raise GenerationError(f"methods: strategy {name!r} given twice")
    return names


def context(
    varying: dict,
    ends: dict,
    box: dict,
    order: tuple = ORDER,
    labels: dict | None = None,
    growing: frozenset = frozenset(),
    allowance: Allowance | None = None,
) -> Context:
    """A strategy context over the registry, in the given order of preference.

    ``order`` holds registry names or :class:`Strategy` subclasses;
    ``growing`` the states and inputs (see :class:`Context`); ``allowance``
    the whole model's work units, which the problem draws on too (None: no
    model-wide limit).
    """
    methods = {}
    for item in order:
        cls = METHODS[item] if isinstance(item, str) else item
        methods[cls.name] = cls()
    return Context(
        varying,
        ends,
        box,
        tuple(methods),
        methods,
        labels or {},
        Budget(model=allowance),
        growing=growing,
    )
