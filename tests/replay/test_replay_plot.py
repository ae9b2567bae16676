"""The replay report: separate roll and pitch, headings without jumps, reboots and GPS loss
marked, words a user knows (a real simulated flight through the real replay)."""

from __future__ import annotations

import numpy as np
import pytest

from mavekf.replay import replay_file

from replay_helpers import make_sim_tlog


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    d = tmp_path_factory.mktemp("plot")
    # a GPS outage and an autopilot reboot in one 90-s flight
    tlog = make_sim_tlog(d / "f.tlog", 90.0, seed=2, extra=("--fault", "gps_outage@40+15", "--fault", "reboot@70+3"))
    s = replay_file(tlog, plot=d / "r.png", keep_recorder=True)
    from mavekf.publish.plot import report_figure

    return s, d / "r.png", report_figure(s["recorder"], "test")


def _jumps(line) -> float:
    y = np.asarray(line.get_ydata(), float)
    d = np.abs(np.diff(y))
    d = d[np.isfinite(d)]
    return float(d.max()) if d.size else 0.0


def test_png_written_and_panels_as_described(report):
    s, png, fig = report
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and s["plot"] == str(png)
    titles = [ax.get_title() for ax in fig.axes]
    assert "roll" in titles and "pitch" in titles  # separate panels
    roll = fig.axes[titles.index("roll")]
    labels = {ln.get_label() for ln in roll.lines}
    assert {"mavekf (ours)", "simulator truth", "the autopilot's estimate"} <= labels
    words = " ".join(t.get_text() for t in fig.legends[0].get_texts())
    assert "ATTITUDE" not in words and "GPI" not in words and "mavekf (ours)" in words
    styles = {ln.get_label(): (ln.get_color(), ln.get_linestyle()) for ln in roll.lines}
    assert len(set(styles.values())) == len(styles)  # each source drawn distinguishably


def test_heading_wrapped_without_jumps(report):
    _, _, fig = report
    ax = next(a for a in fig.axes if a.get_title() == "heading")
    lo, hi = ax.get_ylim()
    assert hi - lo == 360.0
    for ln in ax.lines:
        y = np.asarray(ln.get_ydata(), float)
        assert np.nanmin(y) >= lo and np.nanmax(y) < hi
        assert _jumps(ln) < 90.0, ln.get_label()  # no line across the panel at a wrap


def test_reboot_and_gps_loss_are_marked(report):
    s, _, fig = report
    assert any("reboot" in e["text"] for e in s["events"])
    for ax in fig.axes:
        if ax.get_title() in ("roll", "altitude", "heading"):
            assert any(ln.get_label() == "autopilot reboot" for ln in ax.lines)
            spans = [p for p in ax.patches if p.get_label() == "no usable GPS fix"]
            assert spans, ax.get_title()
            x = spans[0].get_xy() if hasattr(spans[0], "get_xy") else None
            assert x is not None
    words = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "autopilot reboot" in words and "no usable GPS fix" in words


def test_track_uses_equal_scales_and_its_panel(report):
    _, _, fig = report
    ax = next(a for a in fig.axes if a.get_title().startswith("track"))
    assert ax.get_aspect() == 1.0 and ax.get_adjustable() == "datalim"
