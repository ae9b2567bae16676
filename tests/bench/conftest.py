from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "replay"))
from replay_helpers import make_sim_tlog  # noqa: E402


@pytest.fixture(scope="session")
def bench_tlog(tmp_path_factory):
    return make_sim_tlog(tmp_path_factory.mktemp("bench") / "sim40.tlog", 40.0, seed=2)
