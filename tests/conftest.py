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
