"""The Pipeline and its Sink interface (shared by run and replay), with the real
decoder and the real CascadedEKF on a scripted stream."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavekf.config import load_config
from mavekf.decode.mavlink_to_si import MavlinkDecoder
from mavekf.estimation.cascade import CascadedEKF
from mavekf.estimation.events import EstimatorEvent, Severity
from mavekf.pipeline import ATTITUDE, POSITION, STATUS, WIND, Pipeline, Sink

from daemon_helpers import ScriptedAutopilot


class Recorder(Sink):
    def __init__(self):
        self.inputs = 0
        self.estimates = []
        self.refs = []
        self.events = []

    def on_input(self, msg, log_time_s):
        self.inputs += 1

    def on_estimate(self, est, due, log_time_s, boot_time_s):
        self.estimates.append((boot_time_s, due, log_time_s))

    def on_reference(self, ref, log_time_s):
        self.refs.append(ref)

    def on_event(self, text, severity, log_time_s):
        self.events.append((text, severity))


class OnlyEstimates(Sink):
    def __init__(self):
        self.n = 0

    def on_estimate(self, est, due, log_time_s, boot_time_s):
        self.n += 1


class Broken(Sink):
    def on_estimate(self, est, due, log_time_s, boot_time_s):
        raise RuntimeError("a broken plot")


def messages(ap, steps):
    parser = mavlink.MAVLink(None)
    out = []
    for _ in range(steps):
        for data in ap.step():
            out.extend(parser.parse_buffer(data))
    return out


def make(cfg=None, sinks=()):
    cfg = cfg or load_config()
    return Pipeline(MavlinkDecoder(cfg.input), CascadedEKF(cfg.estimator), sinks, cfg.output, cfg.crosscheck)


def test_output_schedule_on_the_autopilot_clock_and_sink_hooks():
    rec, only, broken = Recorder(), OnlyEstimates(), Broken()
    p = make(sinks=[broken, rec, only])
    msgs = messages(ScriptedAutopilot(imu_hz=100), 1000)  # 10 s at 100 Hz
    for i, m in enumerate(msgs):
        p.process(m, log_time_s=1000.0 + i)
    assert rec.inputs == len(msgs)
    assert only.n == len(rec.estimates)  # a broken sink does not starve the others
    assert p.errors  # ... but is counted
    att = [t for t, due, _ in rec.estimates if due & ATTITUDE]
    wind = [t for t, due, _ in rec.estimates if due & WIND]
    pos = [t for t, due, _ in rec.estimates if due & POSITION]
    status = [t for t, due, _ in rec.estimates if due & STATUS]
    span = att[-1] - att[0]
    assert len(att) / span == pytest.approx(50, rel=0.03)  # 50 Hz out of a 100 Hz IMU
    assert len(wind) / span == pytest.approx(5, rel=0.1) and len(pos) / span == pytest.approx(5, rel=0.1)
    assert len(status) / span == pytest.approx(1, rel=0.2)
    assert all(lt is not None and lt >= 1000.0 for _, _, lt in rec.estimates)  # the source's time is passed through
    assert {r.source for r in rec.refs} == {"autopilot"}
    assert any("aligned" in t or "initialised" in t for t, _ in rec.events)
    # the estimator's events keep the severity it gave them (not guessed from words)
    assert any(t.startswith("attitude aligned") and sev == 5 for t, sev in rec.events)


def test_estimator_event_severity_reaches_the_sinks():
    rec = Recorder()
    p = make(sinks=[rec])
    ap = ScriptedAutopilot(imu_hz=100)
    for m in messages(ap, 300):
        p.process(m)
    p.estimator.reset_all("operator asked")
    # the old word search made any line with "diverg" a warning
    p.estimator._event(EstimatorEvent("info", Severity.INFO, "a diverged-sounding note, but only INFO"))
    for m in messages(ap, 100):
        p.process(m)
    sev = dict(rec.events)
    assert sev["estimator reset: operator asked"] == 4
    assert sev["a diverged-sounding note, but only INFO"] == 6
    assert any(t.startswith("attitude aligned") and s == 5 for t, s in rec.events)


def test_every_sample_and_reboot_resets_the_schedule():
    cfg = load_config()
    cfg.output.attitude_every_sample = True
    rec = Recorder()
    p = make(cfg, [rec])
    ap = ScriptedAutopilot(imu_hz=100, boot_offset_s=100.0)
    for m in messages(ap, 300):
        p.process(m)
    n1 = len([1 for _, due, _ in rec.estimates if due & ATTITUDE])
    assert n1 >= 280  # one per IMU sample once aligned (two windows of align_samples)
    ap.reboot(boot_offset_s=0.5)
    for m in messages(ap, 300):
        p.process(m)
    assert any("rebooted" in t and sev == 4 for t, sev in rec.events)
    after = [t for t, due, _ in rec.estimates if t < 10.0]
    assert len(after) >= 280 and after == sorted(after)


def test_evaluation_recorder_rows_hold_exactly_what_it_was_given():
    """The replay recorder packs its rows as bytes (speed): each row must be
    the estimate's and the reference's fields as doubles, column by column,
    None as nan, lat = lon = 0 as no position."""
    import math

    import numpy as np

    from mavekf.evaluation import EST_FIELDS, REF_FIELDS, Recorder
    from mavekf.samples import Reference

    class Both(Sink):
        def __init__(self):
            self.rec = Recorder(boot_of=lambda: 0)
            self.seen = []

        def on_estimate(self, est, due, log_time_s, boot_time_s):
            self.seen.append((est, log_time_s, boot_time_s))
            self.rec.on_estimate(est, due, log_time_s, boot_time_s)

    both = Both()
    p = make(sinks=[both])
    for i, m in enumerate(messages(ScriptedAutopilot(imu_hz=100), 600)):
        p.process(m, log_time_s=None if i % 7 == 0 else 1000.0 + 0.01 * i)
    E = both.rec.estimates()
    assert E.shape == (len(both.seen), len(EST_FIELDS)) and len(both.seen) > 200
    health = ("attitude_test_ratio", "heading_test_ratio", "navigation_test_ratio", "attitude_ok", "heading_ok",
              "navigation_ok", "gps_ok", "mag_used", "airspeed_measured")
    for row, (est, lt, t) in zip(E, both.seen):
        want = [math.nan if lt is None else lt, t, 0.0, *[float(v) for v in est[1:27]],
                *[float(getattr(est.health, n)) for n in health]]
        assert np.array_equal(row, np.array(want), equal_nan=True)
    rec = Recorder()
    refs = [Reference(1.5, "truth", 0.1, -0.2, 3.0, 47.1, 8.2, 500.5, 1.0, 2.0, -0.5, boot=2),
            Reference(1.6, "truth", wind_east_mps=-4.25, phase="loiter", boot=2),
            Reference(1.7, "autopilot", 0.3, 0.2, 0.1, 0.0, 0.0, 12.0, vn_mps=3.0)]
    for r, lt in zip(refs, (10.0, None, 12.0)):
        rec.on_reference(r, lt)
    R = rec.references("truth")
    nan = math.nan
    assert np.array_equal(R, [[2, 1.5, 0.1, -0.2, 3.0, 47.1, 8.2, 500.5, 1.0, 2.0, -0.5, nan, nan, nan, 10.0],
                              [2, 1.6, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, -4.25, nan, nan]], equal_nan=True)
    assert R.shape[1] == 3 + len(REF_FIELDS)
    assert np.array_equal(rec.references("autopilot"), [[0, 1.7, 0.3, 0.2, 0.1, nan, nan, nan, 3.0, nan, nan, nan, nan, nan, 12.0]],
                          equal_nan=True)
    assert len(rec.phases) == 1 and rec.phases[0][:3] == (2, 1.6, "loiter") and math.isnan(rec.phases[0][3])
