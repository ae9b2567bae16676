"""Stage 2 re-admission after the joint magnetometer gate: a field
disturbance is persistent, so samples it lets through the gate (geometry in a
turn) stay refused until the running NIS mean is back to the noise model's."""

import math

import numpy as np

from mavekf.estimation import heading_stage as s2
from mavekf.estimation.settings import HeadingConfig

B0 = (0.2, 0.01, 0.45)  # gauss, ~66° inclination
DT = 0.04  # 25 Hz


def _stage():
    cfg = HeadingConfig()
    st = s2.HeadingStage(cfg)
    st.initialise(0.3, math.radians(0.5))
    return st, cfg


def _z(psi, offset, rng, sd):
    # field as seen with a heading error: measurement for ψ + offset, plus noise
    return s2.h([psi + offset], (0.0, 0.0), B0) + rng.normal(0, sd, 3)


def test_marginal_disturbance_after_a_gated_one_is_refused_then_clean_field_readmitted():
    st, cfg = _stage()
    rng = np.random.default_rng(3)
    psi = 0.3
    for _ in range(25):  # 1 s of a large disturbance: gated
        assert st.correct_mag(_z(psi, math.radians(30), rng, 0.002), B0, 0.0, 0.0, 0.0, 0.0, 0.0, DT) == 0
    assert st.held
    # a smaller offset whose single samples pass the joint gate (NIS < 16.3)
    # but whose mean is far above 3: still refused, heading not pulled
    z = _z(psi, math.radians(12), rng, 0.0)
    st2, _ = _stage()
    st2.correct_mag(z, B0, 0.0, 0.0, 0.0, 0.0, 0.0, DT)
    assert 3.0 < st2.nis_vector < cfg.vector_gate_chi2  # would pass the gate on its own
    for _ in range(50):
        assert st.correct_mag(_z(psi, math.radians(12), rng, 0.0), B0, 0.0, 0.0, 0.0, 0.0, 0.0, DT) == 0
    assert abs(st.psi - psi) < 1e-12
    # the clean field: re-admitted within a few time constants, then fused
    n = 0
    for k in range(int(5.0 / DT)):  # noqa: B007 (k is read after the loop)
        n += st.correct_mag(_z(psi, 0.0, rng, 0.002), B0, 0.0, 0.0, 0.0, 0.0, 0.0, DT)
        if n:
            break
    assert n == 3 and not st.held
    assert k * DT < 4.0 * cfg.readmit_time_constant_s


def test_without_a_gated_sample_the_same_marginal_offset_is_fused():
    st, _ = _stage()
    rng = np.random.default_rng(4)
    assert st.correct_mag(_z(0.3, math.radians(12), rng, 0.0), B0, 0.0, 0.0, 0.0, 0.0, 0.0, DT) == 3
    assert not st.held


def test_readmission_disabled_with_zero():
    cfg = HeadingConfig(readmit_nis_mean=0.0)
    st = s2.HeadingStage(cfg)
    st.initialise(0.3, math.radians(0.5))
    rng = np.random.default_rng(5)
    st.correct_mag(_z(0.3, math.radians(30), rng, 0.0), B0, 0.0, 0.0, 0.0, 0.0, 0.0, DT)
    assert not st.held
    assert st.correct_mag(_z(0.3, 0.0, rng, 0.0), B0, 0.0, 0.0, 0.0, 0.0, 0.0, DT) == 3
