"""Stage 1 of the data flow: the symbolic model a user writes.

``Model`` holds the states, their right-hand sides, inputs, parameters,
tables, prior domains and derived measurements, validated at construction:
every ill-formed model raises :class:`cdci_gen.errors.ModelError` naming the
symbol at fault. ``load_model_file`` runs a model file and returns its
namespace (``model`` and, optionally, ``scenario``).
"""

from cdci_gen.model.loading import load_model_file
from cdci_gen.model.model import Derived, Model

__all__ = ["Derived", "Model", "load_model_file"]
