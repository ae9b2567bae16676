"""The estimators. This package knows no MAVLink, sockets or files: it imports
numpy, :mod:`mavekf.samples`, :mod:`mavekf.constants` and pygeomag (the World
Magnetic Model) only (invariant 2 of the design). The equations are in
``docs/estimator.md``; the interface every estimator offers is
:class:`~mavekf.estimation.interface.Estimator`.

Three estimators share one interface (``update_imu``, ``update_pressure``,
``update_gps``, ``estimate``, ``pop_events``, ``reset_all``,
``set_vehicle``, ``initialised``); :func:`make_estimator` builds the one a
configuration (``[estimator] kind``) or a command line (``--estimator``)
names:

``cascade``  :class:`~mavekf.estimation.cascade.CascadedEKF`, the three-stage EKF
``ins``      :class:`~mavekf.estimation.ins.estimator.InsEstimator`, the full-state navigation filter (default)
``vgo``      :class:`~mavekf.estimation.vgo.VGO`, the complementary-filter baseline
"""

from __future__ import annotations

from typing import Optional

from .settings import ESTIMATOR_KINDS, EstimatorConfig

ALIASES = {"ekf": "cascade"}
"""Older names still accepted on the command line."""

CLI_CHOICES = ESTIMATOR_KINDS + tuple(ALIASES)


def estimator_kind(kind: Optional[str], config: Optional[EstimatorConfig] = None) -> str:
    """The canonical kind: ``kind`` (alias resolved) or, if None, the config's."""
    if kind is None:
        kind = config.kind if config is not None else EstimatorConfig.kind
    kind = ALIASES.get(kind, kind)
    if kind not in ESTIMATOR_KINDS:
        raise ValueError(f"estimator: expected one of {', '.join(ESTIMATOR_KINDS)}, got {kind!r}")
    return kind


def make_estimator(kind: Optional[str] = None, config: Optional[EstimatorConfig] = None):
    """A new estimator of ``kind`` (``None``: ``config.kind``)."""
    config = config if config is not None else EstimatorConfig()
    kind = estimator_kind(kind, config)
    if kind == "ins":
        from .ins.estimator import InsEstimator

        return InsEstimator(config)
    if kind == "vgo":
        from .vgo import VGO

        return VGO(config)
    from .cascade import CascadedEKF

    return CascadedEKF(config)
