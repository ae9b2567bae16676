"""Replay's fast path on real logs gives exactly what the plain path gives.

Fast path: :func:`mavekf.replay.replay_file` (the tlog reader that frames
records itself and decodes only the decoder's types, batches handed to the
pipeline, the output schedule, the recorder's row slices). Plain path:
pymavlink's own ``mavutil.mavlink_connection(file).recv_match()`` loop, every
message decoded, handed one at a time to the same decoder, a cascade and a
recorder through :meth:`Pipeline.process`. Every recorded estimate (all
columns: attitude, position, wind, their σ, the health flags), every
reference row, the phases and the events must be equal, not close: a speed
change that moved one bit of one estimate fails here.

The logs are real autopilot telemetry (ArduPilot copter and plane flights,
ArduPilot SITL's VTOL, an old APM log), intact files only: on a damaged one
mavutil and the reader may legitimately resynchronise at different bytes.
"""

from __future__ import annotations

import lzma
import shutil

import numpy as np
import pytest

ARDUPLANE = "ArduPlane-SITL__master-90700977__banks-wind9.tlog.xz"
INTACT_REAL_TLOGS = (
    "brunoolivieri__mavlink-logs__20211202-132614.tlog",
    "code-lever__mavlink-log__2013-10-13_16-58-51.tlog",
    "ArduPilot__UAVLogViewer__vtol.tlog",
    "MarcusUWA__EAICS__flight.tlog",
)


def plain_path(path):
    """The recorder and pipeline after feeding mavutil's messages one by one."""
    from pymavlink import mavutil

    from mavekf.evaluation import Recorder
    from mavekf.wiring import build_pipeline, open_log

    log_in = open_log(path)  # the decoder and configuration replay uses for this log (its date's field model)
    dec = log_in.decoder
    rec = Recorder(boot_of=lambda: dec.boot)
    pipe = build_pipeline(dec, log_in.config, "cascade", [rec])
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    n = 0
    while (m := conn.recv_match()) is not None:
        pipe.process(m, m._timestamp)
        n += 1
    conn.close()
    pipe.close()
    return rec, pipe, n


def assert_same(path):
    from mavekf.evaluation import EST_INDEX
    from mavekf.replay import replay_file

    s = replay_file(path, estimator="cascade", keep_recorder=True)
    fast = s["recorder"]
    plain, pipe, n_plain = plain_path(path)
    assert s["pipeline_errors"] == {} and pipe.errors == {}
    Ef, Ep = fast.estimates(), plain.estimates()
    assert Ef.shape == Ep.shape and Ef.shape[0] > 50, (Ef.shape, Ep.shape)
    lt = EST_INDEX["log_time_s"]
    # mavutil divides the tlog's µs stamp by 1e6, the reader multiplies by 1e-6:
    # the log time may differ in its last bit, nothing else may
    np.testing.assert_allclose(Ef[:, lt], Ep[:, lt], rtol=0, atol=1e-6)
    others = [i for i in range(Ef.shape[1]) if i != lt]
    assert np.array_equal(Ef[:, others], Ep[:, others], equal_nan=True)
    assert fast.sources == plain.sources and fast.sources
    for src in fast.sources:
        Rf, Rp = fast.references(src), plain.references(src)
        assert np.array_equal(Rf[:, :-1], Rp[:, :-1], equal_nan=True), src
    assert [p[:3] for p in fast.phases] == [p[:3] for p in plain.phases]
    assert [e[1:] for e in fast.events] == [e[1:] for e in plain.events]
    assert [h[1:] for h in fast.health_snapshots] == [h[1:] for h in plain.health_snapshots]
    assert s["messages"] == n_plain
    return Ef.shape[0]


@pytest.mark.parametrize("name", INTACT_REAL_TLOGS)
def test_fast_path_equals_mavutil_path_on_real_logs(shared_data, name):
    path = shared_data / name
    if not path.exists():
        pytest.skip(f"{name} not in {shared_data}")
    assert_same(path)


@pytest.mark.slow
def test_fast_path_equals_mavutil_path_on_arduplane_sitl(shared_data, tmp_path):
    """The 20-minute ArduPlane SITL flight (real firmware, 100 Hz-class telemetry, truth from SIMSTATE)."""
    src = shared_data / ARDUPLANE
    if not src.exists():
        pytest.skip(f"{ARDUPLANE} not in {shared_data}")
    path = tmp_path / "arduplane.tlog"  # mavutil does not read .xz
    with lzma.open(src) as f, open(path, "wb") as g:
        shutil.copyfileobj(f, g)
    assert assert_same(path) > 30_000
