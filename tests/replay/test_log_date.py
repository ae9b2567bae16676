"""A replay evaluates the magnetic field model at the log's own date."""

import struct

from mavekf.config import MavekfConfig
from mavekf.link.tlog_source import first_record_utc
from mavekf.wiring import field_model_at


def _field_model_at_log_date(path, cfg):
    return field_model_at(cfg, first_record_utc(path))


def _tlog_with_stamp(path, unix_s):
    from pymavlink.dialects.v20 import ardupilotmega as mav

    m = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = m.heartbeat_encode(1, 3, 0, 0, 0).pack(m)
    path.write_bytes(struct.pack(">Q", int(unix_s * 1e6)) + hb)


def test_field_model_date_comes_from_the_tlog(tmp_path):
    f = tmp_path / "old.tlog"
    _tlog_with_stamp(f, 1533737165.9)  # 2018-08-08
    cfg = MavekfConfig()
    got = _field_model_at_log_date(f, cfg)
    assert abs(got.estimator.magnetics.wmm_decimal_year - 2018.60) < 0.01
    assert cfg.estimator.magnetics.wmm_decimal_year is None  # the caller's config is not changed


def test_config_year_wins_and_junk_stamps_are_ignored(tmp_path):
    f = tmp_path / "x.tlog"
    _tlog_with_stamp(f, 1533737165.9)
    cfg = MavekfConfig()
    cfg.estimator.magnetics.wmm_decimal_year = 2021.5
    assert _field_model_at_log_date(f, cfg).estimator.magnetics.wmm_decimal_year == 2021.5
    _tlog_with_stamp(f, 12.0)  # a boot-time stamp, not wall clock
    assert _field_model_at_log_date(f, MavekfConfig()).estimator.magnetics.wmm_decimal_year is None

