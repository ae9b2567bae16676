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



LOG171 = "dronekit__dronekit-la-testdata__log171.bin"


def test_field_model_date_comes_from_the_dataflash_gps_time(shared_data):
    """A DataFlash log says its date in the GPS messages (week, ms of week):
    log171.bin was flown on 2015-11-21 (its GPS time in DFReader's stamps)."""
    from mavekf.wiring import open_log

    li = open_log(shared_data / LOG171)
    assert li.log_start_utc is not None and li.log_start_utc.date().isoformat() == "2015-11-21"
    assert abs(li.config.estimator.magnetics.wmm_decimal_year - 2015.89) < 0.01


def test_a_dataflash_replay_does_not_depend_on_the_day_it_is_run(shared_data, monkeypatch):
    """The field model fell back to today's date for DataFlash logs: the
    replay of log171 changed from one day to the next (the crash at its end
    turned the cascade's roll RMS from 6.1 to 16.7 deg between two days)."""
    from mavekf.estimation import magnetics
    from mavekf.replay import replay_file

    runs = []
    dated = magnetics.decimal_year
    for year in (2024.0, 2031.5):  # "today" (no date given) moved; a given date still converts
        monkeypatch.setattr(magnetics, "decimal_year", lambda when=None, y=year: y if when is None else dated(when))
        s = replay_file(shared_data / LOG171, estimator="cascade")
        runs.append(s["errors"]["autopilot"]["all"])
    assert runs[0] == runs[1]
