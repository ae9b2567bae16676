"""``mavekf calibrate``: recovers known bias-vs-temperature coefficients from a log at rest."""

from __future__ import annotations

import random

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from replay_helpers import TlogMaker

G_MG = 9.80665e-3
# truth, in SI: slopes per °C around the mean temperature (30 °C)
GYRO_C0 = (0.004, -0.003, 0.002)          # rad/s at 30 °C
GYRO_C1 = (3.0e-4, -2.0e-4, 1.0e-4)       # rad/s/°C
ACC_C1_MG = (0.8, -0.5, 1.5)              # mG/°C
STATIC_C1_PA = 6.0                        # Pa/°C


def _make_log(path, seconds=600, imu_hz=20):
    rng = random.Random(11)
    mk = TlogMaker(path)
    hb = mavlink.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3)
    n = seconds * imu_hz
    for i in range(n):
        t = i / imu_hz
        temp = 15.0 + 30.0 * i / (n - 1)          # 15 → 45 °C, mean 30
        dT = temp - 30.0
        if i % imu_hz == 0:
            mk.write(hb, t)
        gyro = [round(1000.0 * (GYRO_C0[k] + GYRO_C1[k] * dT) + rng.gauss(0, 1.0)) for k in range(3)]
        acc = [round(ACC_C1_MG[0] * dT + rng.gauss(0, 2.0)),
               round(ACC_C1_MG[1] * dT + rng.gauss(0, 2.0)),
               round(-1000.0 + ACC_C1_MG[2] * dT + rng.gauss(0, 2.0))]
        mk.write(mavlink.MAVLink_raw_imu_message(int(t * 1e6) + 1000, *acc, *gyro, 210, 5, 420, 0, int(round(temp * 100))), t)
        if i % 2 == 0:
            p_hpa = 1000.0 + (STATIC_C1_PA * dT + rng.gauss(0, 1.0)) / 100.0
            mk.write(mavlink.MAVLink_scaled_pressure_message(int(t * 1000) + 1, p_hpa, 0.0, int(round(temp * 100)), 0), t)
    mk.close()
    return path


@pytest.fixture(scope="module")
def rest_log(tmp_path_factory):
    return _make_log(tmp_path_factory.mktemp("cal") / "rest.tlog")


def test_calibrate_recovers_coefficients(rest_log, tmp_path, capsys):
    from mavekf.cli import main
    from mavekf.config import load_config

    toml = tmp_path / "mavekf.toml"
    toml.write_text("[output]\nattitude_rate_hz = 25.0\n")
    assert main(["calibrate", str(rest_log), "--write", str(toml)]) == 0
    out = capsys.readouterr().out
    assert "[estimator.temperature]" in out and "gyro_x" in out
    cfg = load_config(toml)
    assert cfg.output.attitude_rate_hz == 25.0  # other sections kept
    tc = cfg.estimator.temperature
    assert tc.enabled and abs(tc.reference_c - 30.0) < 0.5
    for k in range(3):
        c0, c1 = tc.gyro_rps[k][0], tc.gyro_rps[k][1]
        assert c0 == pytest.approx(GYRO_C0[k], abs=1e-4), k
        assert c1 == pytest.approx(GYRO_C1[k], rel=0.05), k
        a1 = tc.accel_mps2[k][1]
        assert a1 == pytest.approx(ACC_C1_MG[k] * G_MG, rel=0.05), k
    assert tc.static_pa[1] == pytest.approx(STATIC_C1_PA, rel=0.05)


def test_calibrate_without_temperatures_says_so(tmp_path, capsys):
    from mavekf.cli import main

    mk = TlogMaker(tmp_path / "notemp.tlog")
    for i in range(200):
        mk.write(mavlink.MAVLink_raw_imu_message(i * 20000 + 1000, 0, 0, -1000, 0, 0, 0, 200, 0, 400, 0, 0), i * 0.02)
    mk.close()
    assert main(["calibrate", str(tmp_path / "notemp.tlog")]) == 1
    assert "temperature" in capsys.readouterr().err


def test_calibrate_dataflash_leaves_out_motion(shared_data, capsys):
    path = shared_data / "dronekit__dronekit-la-testdata__log171.bin"
    if not path.exists():
        pytest.skip("log171.bin missing")
    from mavekf.cli import main

    assert main(["calibrate", str(path)]) == 0
    out = capsys.readouterr().out
    assert "taken while moving" in out
    assert "gyro_x" in out and "static" in out
    assert not any(w in out.lower() for w in ("nan", "inf "))
