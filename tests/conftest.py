"""Shared fixtures. Tests talk only to 127.0.0.1 and read public logs from
``../shared/data`` (beside the checkout, as in CI); they never copy them."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def shared_data_dir() -> Path:
    env = os.environ.get("MAVEKF_SHARED_DATA")
    return Path(env) if env else REPO.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Folder of public flight logs; tests that need it skip (loudly) without it."""
    d = shared_data_dir()
    if not d.is_dir():
        pytest.skip(f"public flight logs not found at {d} (set MAVEKF_SHARED_DATA)")
    return d


ARDUPLANE = "ArduPlane-SITL__master-90700977__banks-wind9.tlog.xz"


@pytest.fixture(scope="session")
def arduplane_replay(shared_data):
    """The shared ArduPlane SITL flight (real ArduPilot firmware, 23 MB of tlog read
    from its .xz) replayed once with the default configuration and estimator:
    ``(summary, recorder)`` of :func:`mavekf.replay.replay_file`. Several slow tests
    look at this one replay (a replay is ~25 s of CPU); they must not modify it."""
    path = shared_data / ARDUPLANE
    if not path.exists():
        pytest.skip(f"{ARDUPLANE} not in {shared_data}")
    from mavekf.replay import replay_file

    s = replay_file(path, keep_recorder=True)
    rec = s.pop("recorder")
    return s, rec
