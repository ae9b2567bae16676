"""The autopilot's pitot calibration, through real MAVLink bytes: ArduPilot's
press_diff Δp means EAS = √(ARSPD_RATIO·Δp); the decoder delivers the dynamic
pressure q = ½·ρ0·EAS² (ρ0 = 1.225), whatever the source of the ratio
(PARAM_VALUE, the config, the default). Expected values are computed here
from those definitions."""

from __future__ import annotations

import logging

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavekf.config import ConfigError, InputConfig
from mavekf.decode.mavlink_to_si import MavlinkDecoder

from decode_helpers import Wire, heartbeat, param, run, scaled_pressure

RHO0 = 1.225


def q_of(ratio, dp_hpa):
    return 0.5 * RHO0 * ratio * dp_hpa * 100.0


@pytest.fixture
def wire():
    return Wire()


def airspeed_events(dec):
    return [text for kind, text in dec.pop_events() if kind == "airspeed"]


def test_default_ratio_is_ardupilots(wire):
    dec = MavlinkDecoder()
    (p,) = run(dec, wire, [heartbeat(1), scaled_pressure(1000, 950.0, 2.0)])
    assert p.diff_pa == pytest.approx(q_of(1.9936, 2.0), rel=1e-6)
    assert dec.airspeed_cal.source(0) == "default"


def test_param_value_sets_the_ratio_and_a_change_applies_from_then_on_said_once(wire):
    dec = MavlinkDecoder()
    out = run(dec, wire, [heartbeat(1), param("ARSPD_RATIO", 2.4), scaled_pressure(1000, 950.0, 2.0),
                          param("ARSPD_RATIO", 2.4), scaled_pressure(1100, 950.1, 2.0)])
    assert [p.diff_pa for p in out] == [pytest.approx(q_of(2.4, 2.0), rel=1e-6)] * 2
    ev = airspeed_events(dec)
    assert len(ev) == 1 and "ARSPD_RATIO=2.4" in ev[0] and "1.9936" in ev[0]  # the repeat said nothing
    assert dec.airspeed_cal.source(0) == "autopilot"
    out = run(dec, wire, [param("ARSPD_RATIO", 1.8), scaled_pressure(1200, 950.2, 2.0)])
    assert out[0].diff_pa == pytest.approx(q_of(1.8, 2.0), rel=1e-6)
    ev = airspeed_events(dec)
    assert len(ev) == 1 and "changed to 1.8" in ev[0]


def test_config_wins_over_the_autopilot_and_the_disagreement_is_said(wire, caplog):
    dec = MavlinkDecoder(InputConfig(airspeed_ratio=2.1))
    out = run(dec, wire, [heartbeat(1), param("ARSPD_RATIO", 2.4), scaled_pressure(1000, 950.0, 2.0)])
    assert out[0].diff_pa == pytest.approx(q_of(2.1, 2.0), rel=1e-6)
    ev = airspeed_events(dec)
    assert len(ev) == 1 and "disagrees" in ev[0] and "input.airspeed_ratio" in ev[0]
    # the same value from the config and the autopilot: nothing to say
    dec = MavlinkDecoder(InputConfig(airspeed_ratio=2.4))
    run(dec, wire, [heartbeat(1), param("ARSPD_RATIO", 2.4)])
    assert airspeed_events(dec) == []


def test_second_sensor_uses_its_own_ratio_and_primary_selects_it(wire):
    dec = MavlinkDecoder(InputConfig(pressure_source="SCALED_PRESSURE2"))
    out = run(dec, wire, [heartbeat(1), param("ARSPD2_RATIO", 3.0), scaled_pressure(1000, 950.0, 2.0, name="SCALED_PRESSURE2")])
    assert out[0].diff_pa == pytest.approx(q_of(3.0, 2.0), rel=1e-6)
    # ARSPD_PRIMARY=1: the static pressure still comes from SCALED_PRESSURE, the airspeed from sensor 2
    dec = MavlinkDecoder()
    out = run(dec, wire, [heartbeat(1), param("ARSPD2_RATIO", 3.0), param("ARSPD_PRIMARY", 1, mavlink.MAV_PARAM_TYPE_INT8),
                          scaled_pressure(1000, 951.0, 2.0), scaled_pressure(1010, 950.0, 1.5, name="SCALED_PRESSURE2"),
                          scaled_pressure(1050, 951.1, 2.0)])
    first, p = out
    assert first.diff_pa is None  # sensor 2 not heard yet: no airspeed rather than the wrong sensor's
    assert p.static_pa == pytest.approx(95110.0) and p.diff_pa == pytest.approx(q_of(3.0, 1.5), rel=1e-6)
    assert any("ARSPD_PRIMARY=1" in e for e in airspeed_events(dec))


def test_sensor_the_autopilot_does_not_use_is_not_airspeed(wire):
    dec = MavlinkDecoder()
    out = run(dec, wire, [heartbeat(1), param("ARSPD_USE", 0, mavlink.MAV_PARAM_TYPE_INT8), scaled_pressure(1000, 950.0, 2.0)])
    assert out[0].diff_pa is None
    assert any("ARSPD_USE=0" in e for e in airspeed_events(dec))
    dec = MavlinkDecoder(InputConfig(airspeed="on"))
    out = run(dec, wire, [heartbeat(1), param("ARSPD_USE", 0, mavlink.MAV_PARAM_TYPE_INT8), scaled_pressure(1000, 950.0, 2.0)])
    assert out[0].diff_pa == pytest.approx(q_of(1.9936, 2.0), rel=1e-6)
    dec = MavlinkDecoder()
    out = run(dec, wire, [heartbeat(1), param("ARSPD_TYPE", 0, mavlink.MAV_PARAM_TYPE_INT8), scaled_pressure(1000, 950.0, 2.0)])
    assert out[0].diff_pa is None


def test_px4_highres_imu_in_pa_with_scale_and_offset(wire):
    """PX4 fills HIGHRES_IMU's pressures in Pa (the message says hPa) with the
    raw differential pressure; its airspeed is CAS = ASPD_SCALE_1·√(2(Δp − SENS_DPRES_OFF)/ρ0)."""
    dec = MavlinkDecoder()
    fu = 0x3F | 0x200 | 0x400 | 0x1000
    hr = mavlink.MAVLink_highres_imu_message(2_000_000, 0.0, 0.0, -9.8, 0, 0, 0, 0, 0, 0, 95012.0, 152.0, 0, 30.0, fu, 0)
    hr2 = mavlink.MAVLink_highres_imu_message(2_010_000, 0.0, 0.0, -9.8, 0, 0, 0, 0, 0, 0, 95011.0, 152.0, 0, 30.0, fu, 0)
    out = run(dec, wire, [heartbeat(1, autopilot=12), hr, param("ASPD_SCALE_1", 1.1), param("SENS_DPRES_OFF", 2.0), hr2])
    press = [s for s in out if type(s).__name__ == "PressureSample"]
    assert press[0].static_pa == pytest.approx(95012.0, rel=1e-6) and press[0].diff_pa == pytest.approx(152.0, rel=1e-5)
    assert press[1].diff_pa == pytest.approx(1.1**2 * (152.0 - 2.0), rel=1e-5)
    ev = airspeed_events(dec)
    assert any("ASPD_SCALE_1=1.1" in e for e in ev) and any("SENS_DPRES_OFF=2" in e for e in ev)
    assert dec.airspeed_cal.wanted_params(12) == ()


def test_wanted_params_shrink_as_they_arrive(wire):
    dec = MavlinkDecoder()
    cal = dec.airspeed_cal
    assert "ARSPD_RATIO" in cal.wanted_params(3) and "ARSPD2_RATIO" in cal.wanted_params(3)
    run(dec, wire, [heartbeat(1), param("ARSPD_RATIO", 2.0)])
    assert "ARSPD_RATIO" not in cal.wanted_params(3)


@pytest.mark.parametrize("key,value", [("airspeed_ratio", -1.0), ("default_airspeed_ratio", 0.0), ("px4_airspeed_scale", float("nan"))])
def test_bad_config_values_are_errors(key, value):
    with pytest.raises(ConfigError, match=key):
        MavlinkDecoder(InputConfig(**{key: value}))


def test_events_reach_the_log_once(wire, caplog):
    """End to end through the pipeline: one log line for the ratio, none for repeats."""
    from mavekf.config import MavekfConfig
    from mavekf.estimation.cascade import CascadedEKF
    from mavekf.pipeline import Pipeline

    cfg = MavekfConfig()
    dec = MavlinkDecoder(cfg.input)
    pipe = Pipeline(dec, CascadedEKF(cfg.estimator), [], cfg.output, cfg.crosscheck)
    with caplog.at_level(logging.INFO, logger="mavekf.pipeline"):
        for m in [heartbeat(1), param("ARSPD_RATIO", 2.2), param("ARSPD_RATIO", 2.2), scaled_pressure(1000, 950.0, 2.0)]:
            pipe.process(wire.msg(m))
    assert sum("ARSPD_RATIO=2.2" in r.getMessage() for r in caplog.records) == 1


def test_print_config_documents_the_calibration_keys():
    """``mavekf run --print-config`` says what each key means (its field's
    docstring as comments) and still reads back as the defaults."""
    import tomllib

    from mavekf.config import MavekfConfig, dumps_toml, from_dict

    text = dumps_toml(MavekfConfig(), comments=True)
    lines = text.splitlines()
    i = lines.index("airspeed_ratio = 0.0")
    assert lines[i - 4].startswith("# ArduPilot ARSPD_RATIO of airspeed sensor 1")
    assert "# ARSPD_RATIO used while neither the config nor the autopilot gives one" in lines
    assert from_dict(MavekfConfig, tomllib.loads(text)) == MavekfConfig()


def statustext(text, severity=mavlink.MAV_SEVERITY_INFO):
    return mavlink.MAVLink_statustext_message(severity, text.encode())


def test_ardupilots_zero_calibration_is_no_airspeed_and_the_static_pressure_stays(wire):
    """ArduPilot announces its pitot's zero calibration; until the next reading
    after ``calibrated`` press_diff still carries the old zero (2 kPa at rest on
    SITL's first boot: 63 m/s). Those Δp are dropped and counted, the static
    pressure of the same messages is kept, and what follows is airspeed again."""
    dec = MavlinkDecoder()
    run(dec, wire, [heartbeat(1), scaled_pressure(1000, 950.0, 0.05)])
    airspeed_events(dec)
    out = run(dec, wire, [statustext("Airspeed 1 calibration started"), scaled_pressure(1040, 950.01, 20.14),
                          scaled_pressure(1900, 950.02, 20.14), statustext("Airspeed 1 calibrated"),
                          scaled_pressure(2080, 950.03, 20.14),  # sent 80 ms after the text: the old reading
                          scaled_pressure(2240, 950.04, 0.05)])
    assert [p.diff_pa for p in out[:3]] == [None, None, None]
    assert [p.static_pa for p in out] == [pytest.approx(v * 100.0) for v in (950.01, 950.02, 950.03, 950.04)]
    assert out[3].diff_pa == pytest.approx(q_of(1.9936, 0.05), rel=1e-6)
    assert dec.rejected["SCALED_PRESSURE.pitot_calibrating"] == 3
    ev = airspeed_events(dec)
    assert len(ev) == 2 and "calibrating its zero" in ev[0] and "Airspeed 1 calibrated" in ev[1]


def test_zero_calibration_ended_by_the_offset_or_by_the_timeout_and_of_sensor_2_only(wire):
    dec = MavlinkDecoder()
    out = run(dec, wire, [heartbeat(1), scaled_pressure(1000, 950.0, 0.05), statustext("Airspeed 1 calibration started"),
                          scaled_pressure(1100, 950.1, 20.0), param("ARSPD_OFFSET", 2000.0),
                          scaled_pressure(1200, 950.2, 20.0), scaled_pressure(1500, 950.3, 0.06)])
    assert [p.diff_pa is None for p in out] == [False, True, True, False]  # the offset's report: over from the next reading
    # the text lost: after ZERO_CAL_TIMEOUT_S (5 s) the pressure is airspeed again, and that is said
    dec = MavlinkDecoder()
    out = run(dec, wire, [heartbeat(1), scaled_pressure(1000, 950.0, 0.05), statustext("Airspeed 1 calibration started"),
                          scaled_pressure(5900, 950.1, 0.05), scaled_pressure(6100, 950.2, 0.05)])
    assert [p.diff_pa is None for p in out] == [False, True, False]
    assert any("no end" in e for e in airspeed_events(dec))
    # sensor 2's calibration leaves sensor 1's pressure alone
    dec = MavlinkDecoder()
    out = run(dec, wire, [heartbeat(1), scaled_pressure(1000, 950.0, 0.05), statustext("Airspeed 2 calibration started"),
                          scaled_pressure(1100, 950.1, 0.05)])
    assert out[1].diff_pa is not None


def test_a_calibration_text_from_another_component_changes_nothing(wire):
    """Only the autopilot's own texts count (a GCS or a companion could relay anything)."""
    dec = MavlinkDecoder()
    run(dec, wire, [heartbeat(1), scaled_pressure(1000, 950.0, 0.05)])
    dec.feed(wire.msg(statustext("Airspeed 1 calibration started"), sysid=1, compid=190))
    (p,) = run(dec, wire, [scaled_pressure(1100, 950.1, 0.05)])
    assert p.diff_pa is not None and "SCALED_PRESSURE.pitot_calibrating" not in dec.rejected
