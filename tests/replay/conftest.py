from __future__ import annotations

import pytest

from replay_helpers import make_sim_tlog


@pytest.fixture(scope="session")
def sim_tlog(tmp_path_factory):
    """A 60-s flight of the simulated flying wing (all four phases), made once."""
    return make_sim_tlog(tmp_path_factory.mktemp("sim") / "sim60.tlog", 60.0, seed=3)
