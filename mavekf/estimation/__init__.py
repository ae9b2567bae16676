"""The estimators. This package knows no MAVLink, sockets or files: it imports
numpy and :mod:`mavekf.samples` only (invariant 2 of the design)."""
