"""Package layout (the metadata is in pyproject.toml).

The top-level ``models/`` and ``generated/`` folders are installed as the
subpackages ``cdci_gen.models`` and ``cdci_gen.generated``: every ``*.py``
in them ships, so a new model file needs no entry here. The C sources of the
compiled path (``cdci_gen/runtime/c/``, read through importlib.resources by
``runtime/compiled.py``) ship as package data.
"""

from setuptools import find_packages, setup

MAPPED = {"cdci_gen.models": "models", "cdci_gen.generated": "generated"}

setup(
    packages=[*find_packages(include=["cdci_gen", "cdci_gen.*"]), *MAPPED],
    package_dir=MAPPED,
    package_data={"cdci_gen.runtime.c": ["*.c", "*.h"]},
)
