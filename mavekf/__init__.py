"""mavekf: a MAVLink companion-computer state estimator (a full-state navigation
EKF, ``InsEstimator``, by default; the paper's three-stage ``CascadedEKF``; ``VGO``).

The library API, for a program that brings its own samples::

    from mavekf import CascadedEKF, EstimatorConfig, ImuSample, PressureSample, GpsFix

    ekf = CascadedEKF(EstimatorConfig())   # InsEstimator and VGO have the same interface
    ekf.update_imu(ImuSample(time_s=0.01, p_rps=0.0, q_rps=0.0, r_rps=0.0,
                             ax_mps2=0.0, ay_mps2=0.0, az_mps2=-9.81))
    est = ekf.estimate          # an Estimate, or None before stage 1 is aligned
    for ev in ekf.pop_events():  # typed events: kind, severity, text, stage
        print(ev.severity.name, ev.text)

Samples are SI on the autopilot's clock (:mod:`mavekf.samples`); the
estimators, their models and equations are described in ``docs/estimator.md``.
The names below are imported on first use, so ``import mavekf`` stays cheap
for the command-line tools.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

_EXPORTS = {
    "CascadedEKF": "mavekf.estimation.cascade",
    "VGO": "mavekf.estimation.vgo",
    "InsEstimator": "mavekf.estimation.ins.estimator",
    "make_estimator": "mavekf.estimation",
    "EstimatorConfig": "mavekf.estimation.settings",
    "ImuSample": "mavekf.samples",
    "PressureSample": "mavekf.samples",
    "GpsFix": "mavekf.samples",
    "Estimate": "mavekf.samples",
    "EstimatorHealth": "mavekf.samples",
}

__all__ = [
    "VGO", "CascadedEKF", "Estimate", "EstimatorConfig", "EstimatorHealth",
    "GpsFix", "ImuSample", "InsEstimator", "PressureSample", "make_estimator",
]

if TYPE_CHECKING:
    from mavekf.estimation import make_estimator
    from mavekf.estimation.cascade import CascadedEKF
    from mavekf.estimation.ins.estimator import InsEstimator
    from mavekf.estimation.settings import EstimatorConfig
    from mavekf.estimation.vgo import VGO
    from mavekf.samples import Estimate, EstimatorHealth, GpsFix, ImuSample, PressureSample


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'mavekf' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # the next access does not come back here
    return value


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)
