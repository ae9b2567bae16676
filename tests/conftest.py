"""Shared fixtures. Tests talk only to 127.0.0.1 and read public logs from
``../shared/data`` (beside the checkout, as in CI); they never copy them."""

from __future__ import annotations

import fcntl
import os
import tempfile
import uuid
from contextlib import contextmanager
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
    """``public_replay(NAME[, ESTIMATOR])`` → ``(summary, recorder)`` of :func:`mavekf.replay.replay_file`
    on the public log NAME with the default configuration and estimator (or ESTIMATOR), replayed once per
    session however many tests look at it (the summary is a fresh copy each time; the
    recorder is shared: read it, do not feed it). Skips when the log is missing."""
    import copy

    from mavekf.replay import replay_file

    cache: dict = {}

    def replay(name: str, estimator=None):
        key = (name, estimator)
        if key not in cache:
            path = shared_data / name
            if not path.exists():
                pytest.skip(f"{name} not in {shared_data}")
            s = replay_file(path, keep_recorder=True, estimator=estimator)
            cache[key] = (s, s.pop("recorder"))
        s, rec = cache[key]
        return copy.deepcopy(s), rec

    return replay


@pytest.fixture(scope="session")
def arduplane_replay(public_replay):
    """The shared ArduPlane SITL flight (real ArduPilot firmware, 23 MB of tlog read
    from its .xz) through the cascade (issue 10's yardstick; the INS's figures:
    tests/replay/test_replay_public_logs_ins.py): ``(summary, recorder)``, replayed
    once (~25 s of CPU) for every slow test that looks at it."""
    return public_replay(ARDUPLANE, "cascade")


# --- Running the suite on several cores (pytest-xdist, `-n auto` in pyproject.toml) ---
#
# Each test file goes to one worker whole (its module fixtures are built once), and files
# that read the same expensive session fixture go together. Tests whose assertions depend
# on wall-clock behaviour (live links at a rate, latency, a real-time simulator feeding a
# daemon, MAVProxy and MAVSDK as clients) must not share the CPU with another worker's
# number crunching: they take an exclusive lock that every other test takes shared, so
# they run alone, as they would in a serial run.

# files whose tests run alone; a single test elsewhere can be marked @pytest.mark.realtime, and
# one in these files that asserts nothing about time (a pure function, a CLI error) @pytest.mark.no_wall_clock
REALTIME_FILES = ("tests/daemon/", "tests/sitl/test_links.py", "tests/bench/test_bench_latency.py")
NOT_REALTIME_FILES = ("tests/daemon/test_output_encoding.py", "tests/daemon/test_pipeline.py",  # no live link
                      "tests/daemon/test_deploy.py")

# files that share an expensive session fixture (one replay of the ArduPlane flight, ~25 s)
SHARED_FIXTURE_GROUPS = {
    "public_logs": ("tests/replay/test_replay_formats.py", "tests/replay/test_replay_public_logs.py",
                    "tests/replay/test_flights_follow_gps.py", "tests/replay/test_real_logs_accuracy.py",
                    "tests/bench/test_bench_reallog.py"),
}

# the longest files start first, so that no worker is left with one at the end
LONGEST_FIRST = ("tests/estimation/test_ins.py", "tests/faults/test_pitot_blockage.py", "tests/faults/test_scenarios.py",
                 "tests/bench/test_bench_reallog.py", "tests/faults/test_soak.py", "tests/estimation/test_cascade.py",
                 "tests/replay/test_replay_public_logs_ins.py", "tests/replay/test_replay_cli.py")


@pytest.fixture(scope="session")
def load_tool():
    """``load_tool(NAME)`` → the module ``tools/NAME.py`` (the tools are scripts, not a package)."""
    import importlib.util

    def load(name: str):
        spec = importlib.util.spec_from_file_location(name, Path(__file__).resolve().parents[1] / "tools" / f"{name}.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod

    return load


def pytest_configure(config):
    config.addinivalue_line("markers", "realtime: asserts wall-clock behaviour; runs alone under pytest-xdist")
    config.addinivalue_line("markers", "no_wall_clock: in a real-time file but asserts nothing about time; runs beside others")
    # the controller names the run, so that it can remove the workers' lock files after it
    if not hasattr(config, "workerinput") and getattr(config.option, "testrunuid", "") is None:
        config.option.testrunuid = uuid.uuid4().hex


def pytest_unconfigure(config):
    run = getattr(config.option, "testrunuid", None)
    if run and not hasattr(config, "workerinput"):
        for p in _lock_paths(run):
            p.unlink(missing_ok=True)


def _rel(item) -> str:
    return Path(item.fspath).resolve().relative_to(REPO).as_posix()


def pytest_collection_modifyitems(config, items):
    has_module_fixture: dict = {}
    for item in items:
        rel = _rel(item)
        if rel.startswith(REALTIME_FILES) and rel not in NOT_REALTIME_FILES and not item.get_closest_marker("no_wall_clock"):
            item.add_marker(pytest.mark.realtime)
        group = next((g for g, files in SHARED_FIXTURE_GROUPS.items() if rel in files), None)
        if group is None:
            if rel not in has_module_fixture:
                text = Path(item.fspath).read_text()
                has_module_fixture[rel] = 'scope="module"' in text or 'scope="session"' in text
            # a file with a module fixture stays whole on one worker (the fixture is built once);
            # the tests of any other file are spread one by one
            group = rel if has_module_fixture[rel] else None
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))
    # the tests that run alone first, in one block: each switch between them and the others
    # leaves a worker idle until the other's current test ends; then the longest files
    rank = {f: i for i, f in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda it: (it.get_closest_marker("realtime") is None, rank.get(_rel(it), len(rank))))  # stable


def _lock_paths(run: str) -> tuple[Path, Path]:
    base = Path(tempfile.gettempdir()) / f"mavekf-pytest-{run}"
    return base.with_suffix(".gate"), base.with_suffix(".cpu")


@contextmanager
def _flock(path: Path, mode: int):
    with open(path, "a") as f:
        fcntl.flock(f, mode)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_protocol(item, nextitem):
    run = os.environ.get("PYTEST_XDIST_TESTRUNUID")
    if not run or not os.environ.get("PYTEST_XDIST_WORKER"):
        yield  # one process: nothing runs beside this test
        return
    gate, cpu = _lock_paths(run)
    # readers-writer lock with writer priority: a real-time test holds the gate while it
    # waits for the CPU lock, so no new test starts meanwhile
    if item.get_closest_marker("realtime"):
        with _flock(gate, fcntl.LOCK_EX):
            f = open(cpu, "a")
            fcntl.flock(f, fcntl.LOCK_EX)
    else:
        with _flock(gate, fcntl.LOCK_EX):
            pass
        f = open(cpu, "a")
        fcntl.flock(f, fcntl.LOCK_SH)
    try:
        yield
    finally:
        fcntl.flock(f, fcntl.LOCK_UN)
        f.close()
