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
def public_replay(shared_data):
    """``public_replay(NAME)`` → ``(summary, recorder)`` of :func:`mavekf.replay.replay_file`
    on the public log NAME with the default configuration and estimator, replayed once per
    session however many tests look at it (the summary is a fresh copy each time; the
    recorder is shared: read it, do not feed it). Skips when the log is missing."""
    import copy

    from mavekf.replay import replay_file

    cache: dict = {}

    def replay(name: str):
        if name not in cache:
            path = shared_data / name
            if not path.exists():
                pytest.skip(f"{name} not in {shared_data}")
            s = replay_file(path, keep_recorder=True)
            cache[name] = (s, s.pop("recorder"))
        s, rec = cache[name]
        return copy.deepcopy(s), rec

    return replay


@pytest.fixture(scope="session")
def arduplane_replay(public_replay):
    """The shared ArduPlane SITL flight (real ArduPilot firmware, 23 MB of tlog read
    from its .xz): ``(summary, recorder)``, replayed once (~25 s of CPU) for every slow
    test that looks at it."""
    return public_replay(ARDUPLANE)
