"""The logs people have: PX4 ULog, compressed files, and a light install (real files, the real CLI)."""

from __future__ import annotations

import bz2
import csv
import gzip
import json
import lzma
import math
import subprocess
import sys

import pytest

from mavekf.replay import replay_file

ULOG = "PX4__pyulog__sample_px4_events.ulg"


def cli(*args, blocked=(), timeout=300):
    """``mavekf ARGS`` in a fresh interpreter, with the ``blocked`` packages uninstallable."""
    code = ("import sys\n"
            f"for name in {list(blocked)!r}: sys.modules[name] = None  # import raises ImportError\n"
            "from mavekf.cli import main\n"
            "sys.exit(main(sys.argv[1:]))\n")
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True, timeout=timeout)


def compress(src, dst, kind):
    data = src.read_bytes()
    if kind == "xz":
        out = lzma.compress(data)
    elif kind == "gz":
        out = gzip.compress(data)
    elif kind == "bz2":
        out = bz2.compress(data)
    else:
        import zstandard

        out = zstandard.ZstdCompressor().compress(data)
    dst.write_bytes(out)
    return dst


def same_replay(a: dict, b: dict) -> None:
    assert a["format"] == b["format"] and a["estimates"] == b["estimates"] > 100
    assert a["samples"] == b["samples"]
    for src, phases in a["errors"].items():
        for q, st in phases["all"].items():
            assert b["errors"][src]["all"][q]["rms"] == pytest.approx(st["rms"], rel=1e-9), (src, q)


@pytest.fixture(scope="module")
def plain(sim_tlog):
    """The plain simulator tlog replayed once, for every compression to be compared with."""
    return replay_file(sim_tlog)


@pytest.mark.parametrize("kind", ["xz", "gz", "bz2", "zst"])
def test_compressed_tlog_replays_as_the_plain_one(sim_tlog, plain, tmp_path, kind):
    packed = compress(sim_tlog, tmp_path / f"flight.tlog.{kind}", kind)
    s = replay_file(packed, out=tmp_path / "copy.tlog")
    same_replay(plain, s)
    # the output tlog copies every input packet, decompressed
    assert s["out"]["input_packets"] == plain["messages"]


def test_compressed_dataflash_and_ulog_replay_as_the_plain_ones(shared_data, tmp_path):
    # both replays here, back to back: a log without a date gets the WMM at the start of
    # today (UTC), the same for both unless midnight falls between them
    for name, kind in (("dronekit__dronekit-la-testdata__log171.bin", "gz"), (ULOG, "xz")):
        path = shared_data / name
        if not path.exists():
            pytest.skip(f"{name} not in {shared_data}")
        same_replay(replay_file(path), replay_file(compress(path, tmp_path / f"{name}.{kind}", kind)))
    assert not list(tmp_path.glob("mavekf-*")), "the DataFlash log's temporary copy is removed"


@pytest.mark.slow
def test_the_shared_arduplane_flight_replays_from_its_xz(arduplane_replay):
    s, _ = arduplane_replay  # replay_file on the .xz (the CLI's JSON is tested on the simulator's logs)
    assert s["format"] == "tlog" and s["estimates"] > 10000
    assert s["errors"]["truth"]["all"]["roll_deg"]["rms"] < 5.0


def test_px4_ulog_replays_through_the_same_pipeline(shared_data, tmp_path):
    path = shared_data / ULOG
    if not path.exists():
        pytest.skip(f"{ULOG} not in {shared_data}")
    out = tmp_path / "est.csv"
    p = cli("replay", path, "--json", "--csv", out, "--reference", "--out", tmp_path / "est.tlog")
    assert p.returncode == 0, p.stderr[-2000:]
    s = json.loads(p.stdout)
    assert s["format"] == "ulog" and s["vehicle"]["fixed_wing"] is False  # MAV_TYPE 2: a quadrotor
    assert 240.0 < s["imu_rate_hz"] < 260.0  # sensor_combined, not a telemetry stream
    assert s["samples"]["gps"] > 400 and s["samples"]["pressure"] > 500
    assert s["sensors"]["magnetometer_used"] > 0.9
    ap = s["errors"]["autopilot"]["all"]
    # PX4's EKF2 on the same sensors: attitude and position agree closely on this short flight
    assert ap["roll_deg"]["rms"] < 1.0 and ap["pitch_deg"]["rms"] < 1.0 and ap["yaw_deg"]["rms"] < 5.0
    assert ap["hpos_m"]["rms"] < 2.0 and ap["alt_m"]["rms"] < 2.0
    assert s["out"]["our_packets"] > 1000 and s["out"]["input_packets"] == 0  # nothing MAVLink to copy
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == s["estimates"]
    both = [r for r in rows if r["autopilot_roll_deg"] and r["roll_deg"]]
    assert len(both) > 0.9 * len(rows)
    d = [float(r["roll_deg"]) - float(r["autopilot_roll_deg"]) for r in both]
    assert math.sqrt(sum(x * x for x in d) / len(d)) < 1.0


def test_csv_wind_and_altitude_columns_read_as_named(sim_tlog, tmp_path):
    s = replay_file(sim_tlog, csv=tmp_path / "w.csv", reference=True)
    with open(tmp_path / "w.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert "alt_msl_m" in rows[0] and "alt_m" not in rows[0]
    last = rows[-1]
    wn, we = float(last["wind_n_mps"]), float(last["wind_e_mps"])
    speed, frm = float(last["wind_speed_mps"]), float(last["wind_from_deg"])
    assert speed == pytest.approx(math.hypot(wn, we), abs=2e-3)
    # the air moves towards (wn, we): it comes from the opposite bearing
    assert 0.0 <= frm < 360.0
    assert math.cos(math.radians(frm)) * speed == pytest.approx(-wn, abs=5e-3)
    assert math.sin(math.radians(frm)) * speed == pytest.approx(-we, abs=5e-3)
    # the simulator blows 4 m/s from 045° by default (sitl --wind); truth columns carry it
    assert float(last["truth_wind_from_deg"]) == pytest.approx(45.0, abs=20.0)
    assert abs(frm - float(last["truth_wind_from_deg"])) < 30.0
    assert s["csv"]["reference_columns"] is True
    assert float(last["truth_alt_msl_m"]) == pytest.approx(float(last["alt_msl_m"]), abs=15.0)


def test_without_pyulog_a_ulog_says_how_to_read_it(shared_data):
    path = shared_data / ULOG
    if not path.exists():
        pytest.skip(f"{ULOG} not in {shared_data}")
    p = cli("replay", path, blocked=["pyulog"])
    assert p.returncode == 1 and "Traceback" not in p.stderr
    assert "pip install 'mavekf[replay]'" in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_without_matplotlib_plot_says_how_to_get_it_and_run_needs_none(sim_tlog, tmp_path):
    p = cli("replay", sim_tlog, "--plot", tmp_path / "r.png", blocked=["matplotlib"])
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert p.stderr.strip() == "mavekf replay: --plot needs matplotlib: pip install 'mavekf[plot]'"
    # the daemon and a replay without --plot import none of the extras
    code = ("import sys\n"
            "for n in ('matplotlib', 'tqdm', 'pyulog', 'zstandard'): sys.modules[n] = None\n"
            "import mavekf.daemon, mavekf.wiring, mavekf.replay\n"
            "from mavekf.cli import build_parser\n"
            "build_parser().parse_args(['run', '--master', 'udpin:127.0.0.1:0'])\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    p = cli("replay", sim_tlog, "--json", blocked=["matplotlib", "tqdm", "pyulog", "zstandard"])
    assert p.returncode == 0, p.stderr[-2000:]
