"""The paper's case studies, each a subpackage (``railway``)."""
