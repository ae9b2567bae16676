"""``mavekf replay`` as a user runs it (the real CLI in a subprocess, real files on disk):
outputs never overwrite a log or leave half a file; files that are no log, and
bad arguments, end in one clear line and a non-zero exit, never a traceback."""

from __future__ import annotations

import hashlib
import json
import os
import random
import signal
import subprocess
import sys
import time
import zlib
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavekf.sitl_process import sitl_command

from replay_helpers import TlogMaker


def replay(*args, timeout=300, **kw):
    return subprocess.run([sys.executable, "-m", "mavekf.cli", "replay", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, **kw)


def digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def one_clear_line(p, *words):
    """Non-zero exit, no traceback, and the words on one line of stderr."""
    assert p.returncode != 0, p.stdout[-500:]
    assert "Traceback" not in p.stderr, p.stderr[-2000:]
    lines = [ln for ln in p.stderr.splitlines() if all(w in ln for w in words)]
    assert lines, p.stderr[-2000:]


def test_an_output_that_names_the_input_is_refused(sim_tlog, tmp_path):
    before = digest(sim_tlog)
    for flag in ("--out", "--csv", "--plot"):
        p = replay(sim_tlog, flag, sim_tlog)
        assert p.returncode == 2
        one_clear_line(p, str(sim_tlog), "is an input log", "--force")
    assert digest(sim_tlog) == before


def test_an_existing_output_is_kept_unless_force(sim_tlog, tmp_path):
    out = tmp_path / "est.csv"
    out.write_text("keep me\n")
    p = replay(sim_tlog, "--csv", out)
    one_clear_line(p, str(out), "exists")
    assert out.read_text() == "keep me\n"
    p = replay(sim_tlog, "--csv", out, "--force")
    assert p.returncode == 0, p.stderr
    assert out.read_text().startswith("log_time_s,")
    # the same file named for two outputs is refused, force or not
    p = replay(sim_tlog, "--csv", out, "--out", out, "--force")
    one_clear_line(p, "named for two outputs")


def test_a_failed_replay_leaves_no_output_and_no_temporary_file(tmp_path):
    mk = TlogMaker(tmp_path / "no_imu.tlog")
    for i in range(30):
        mk.write(mavlink.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3), i * 1.0)
    mk.close()
    p = replay(tmp_path / "no_imu.tlog", "--out", tmp_path / "o.tlog", "--csv", tmp_path / "o.csv")
    assert p.returncode == 1
    one_clear_line(p, "no_imu.tlog", "30 tlog records but no IMU data")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["no_imu.tlog"]


@pytest.mark.slow
def test_an_interrupted_replay_leaves_no_half_file(sim_tlog, tmp_path):
    big = tmp_path / "long.tlog"
    big.write_bytes(sim_tlog.read_bytes() * 6)  # six flights back to back (reboots): several seconds of replay
    out = tmp_path / "est.tlog"
    # SIGINT at its default in the child: a suite run in the background (``pytest &``) ignores it, the
    # child inherits that and Python then installs no KeyboardInterrupt handler (the replay ran to the end)
    proc = subprocess.Popen([sys.executable, "-m", "mavekf.cli", "replay", str(big), "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.monotonic()
    while not any(x.name.endswith(".part") for x in tmp_path.iterdir()):
        assert proc.poll() is None and time.monotonic() - t0 < 60
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err[-2000:]
    assert sorted(x.name for x in tmp_path.iterdir()) == ["long.tlog"]


def test_files_that_are_no_log_are_errors(tmp_path):
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    noise = tmp_path / "noise.tlog"
    noise.write_bytes(random.Random(7).randbytes(100_000))
    png = tmp_path / "picture.tlog"  # a real PNG: signature, IHDR, IDAT, IEND
    raw = b"\x00" + b"\xff\x00\x00" * 64
    png.write_bytes(b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", bytes.fromhex("0000004000000001") + b"\x08\x02\x00\x00\x00")
                    + _chunk(b"IDAT", zlib.compress(raw)) + _chunk(b"IEND", b""))
    folder = tmp_path / "a_folder.tlog"
    folder.mkdir()
    for f, words in ((empty, ("empty file",)), (noise, ("no MAVLink record found",)),
                     (png, ("no MAVLink record found",)), (folder, ("is a folder",)),
                     (tmp_path / "missing.tlog", ("no such file",))):
        p = replay(f)
        one_clear_line(p, str(f), *words)
        assert "0 estimates" not in p.stdout


def _chunk(kind: bytes, data: bytes) -> bytes:
    return len(data).to_bytes(4, "big") + kind + data + zlib.crc32(kind + data).to_bytes(4, "big")


def test_bad_arguments_are_one_line_errors(sim_tlog, tmp_path):
    cases = [
        (("--out", tmp_path / "nowhere" / "x.tlog"), ("folder", "does not exist")),
        (("--plot", tmp_path / "nowhere" / "x.png"), ("folder", "does not exist")),
        (("--dialect", "klingon"), ("--dialect klingon", "no such dialect")),
        (("--jobs", "0"), ("--jobs", "at least 1")),
        (("--jobs", "-1"), ("--jobs", "at least 1")),
        (("--log-level", "LOUD"), ("--log-level", "not a logging level")),
        (("--reference",), ("--reference", "--csv")),
    ]
    cfg = tmp_path / "neg.toml"
    cfg.write_text("[output]\nwind_rate_hz = -5.0\n")
    cases.append((("--config", cfg), ("output.wind_rate_hz", "negative")))
    for extra, words in cases:
        p = replay(sim_tlog, *extra)
        assert p.returncode == 2, (extra, p.stderr)
        one_clear_line(p, *words)
    assert os.listdir(tmp_path) == ["neg.toml"]


def test_sitl_fault_window_outside_the_flight_is_an_error(tmp_path):
    p = subprocess.run(sitl_command("--tlog", tmp_path / "f.tlog", "--duration", "100", "-q",
                                    "--fault", "gps_outage@90+20"), capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    one_clear_line(p, "gps_outage@90+20", "outside the flight", "--duration 100")
    assert not (tmp_path / "f.tlog").exists()


def test_piped_into_head_ends_quietly(sim_tlog):
    p = subprocess.run(f"'{sys.executable}' -m mavekf.cli replay '{sim_tlog}' | head -n 1", shell=True,
                       capture_output=True, text=True, timeout=300)
    assert p.stdout.count("\n") == 1 and str(sim_tlog) in p.stdout
    assert "Traceback" not in p.stderr and "BrokenPipe" not in p.stderr, p.stderr


def test_events_carry_their_log_time_and_the_samples_line_reads(sim_tlog):
    p = replay(sim_tlog, "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["events"], "a flight has events (initialised, GPS, ...)"
    for e in s["events"]:
        assert e["t_s"] is not None and 0.0 <= e["t_s"] <= s["duration_s"] + 1.0
        assert e["log_time_s"] > 1e9 and e["text"]
    p = replay(sim_tlog)
    lines = p.stdout.splitlines()
    samples = next(ln for ln in lines if ln.strip().startswith("samples:"))
    assert "{" not in samples and " IMU" in samples and " GPS" in samples
    i = lines.index("  events (log time since the start):")
    assert lines[i + 1].strip().startswith("+") and " s  " in lines[i + 1]


def test_warnings_are_not_glued_onto_the_progress_bar(shared_data):
    """On a terminal the bar is drawn on stderr; a warning during the replay (log171's
    crash) starts a line of its own and carries the log time it happened at."""
    import pty

    path = shared_data / "dronekit__dronekit-la-testdata__log171.bin"
    if not path.exists():
        pytest.skip("log171.bin missing")
    import fcntl
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))  # a terminal 120 columns wide
    proc = subprocess.Popen([sys.executable, "-m", "mavekf.cli", "replay", str(path)],
                            stdout=subprocess.PIPE, stderr=slave, stdin=subprocess.DEVNULL)
    os.close(slave)
    err = b""
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        err += chunk
    proc.communicate(timeout=300)
    os.close(master)
    assert proc.returncode == 0
    text = err.decode(errors="replace")
    assert "%|" in text  # the bar was drawn
    warnings = [i for i in range(len(text)) if text.startswith("WARNING", i)]
    assert warnings, text[-2000:]
    for i in warnings:
        assert i == 0 or text[i - 1] in "\r\n", repr(text[max(0, i - 80):i + 40])
        assert text.startswith("WARNING mavekf.pipeline: [log ", i) or "[log " in text[i:i + 120]
