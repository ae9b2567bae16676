"""The library's public names import from the package root, lazily."""

import subprocess
import sys

import pytest

import mavekf


def test_public_names_are_the_implementations():
    from mavekf import (
        VGO,
        CascadedEKF,
        Estimate,
        EstimatorConfig,
        EstimatorHealth,
        GpsFix,
        ImuSample,
        PressureSample,
        samples,
    )
    from mavekf.estimation import cascade, settings, vgo

    assert CascadedEKF is cascade.CascadedEKF and VGO is vgo.VGO
    assert EstimatorConfig is settings.EstimatorConfig
    assert (ImuSample, PressureSample, GpsFix, Estimate, EstimatorHealth) == (
        samples.ImuSample, samples.PressureSample, samples.GpsFix, samples.Estimate, samples.EstimatorHealth)
    assert set(mavekf.__all__) <= set(dir(mavekf))


def test_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'Kalman'"):
        mavekf.Kalman  # noqa: B018


def test_import_mavekf_loads_no_estimator():
    """The command-line tools import ``mavekf`` first: that must not cost numpy."""
    code = "import sys, mavekf; print('numpy' in sys.modules, 'mavekf.estimation' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


def _estimator_classes():
    """Every estimator a user can select (``--estimator``), and those the package root exports."""
    from mavekf.config import MavekfConfig
    from mavekf.wiring import ESTIMATOR_KINDS, make_estimator

    classes = {type(make_estimator(kind, MavekfConfig())) for kind in ESTIMATOR_KINDS}
    classes |= {mavekf.CascadedEKF, mavekf.VGO, mavekf.InsEstimator}
    return sorted(classes, key=lambda c: c.__name__)


@pytest.mark.parametrize("cls", _estimator_classes(), ids=lambda c: c.__name__)
def test_every_public_member_of_an_estimator_is_documented(cls):
    import inspect

    from mavekf.estimation.interface import Estimator

    assert Estimator in cls.__mro__
    undocumented = [m for m, v in inspect.getmembers(cls)
                    if not m.startswith("_") and not isinstance(v, (int, float, str)) and not inspect.getdoc(v)]
    assert undocumented == []
