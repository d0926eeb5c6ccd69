"""The single source of the cdci-gen version (written into generated headers)."""

__version__ = "0.1.0"
