"""The estimators. This package knows no MAVLink, sockets or files: it imports
numpy, :mod:`mavekf.samples`, :mod:`mavekf.constants` and pygeomag (the World
Magnetic Model) only (invariant 2 of the design). The equations are in
``docs/estimator.md``; the interface every estimator offers is
:class:`~mavekf.estimation.interface.Estimator`."""
