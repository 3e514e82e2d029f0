"""Fixtures shared by test files."""

import atexit
import os
import shutil
import tempfile

import pytest

# The on-disk cache (orient_opt.disk_cache) never in the user's home, and off unless a test
# turns it on (tests/test_disk_cache.py: each test its own folder), so no test gets another
# test's entries; set before any test (and any subprocess a test starts) runs.
os.environ["ORIENT_OPT_CACHE_DIR"] = tempfile.mkdtemp(prefix="orient_opt_test_cache_")
atexit.register(shutil.rmtree, os.environ["ORIENT_OPT_CACHE_DIR"], ignore_errors=True)
os.environ["ORIENT_OPT_CACHE"] = "0"


@pytest.fixture
def disk_cache_on(tmp_path_factory, monkeypatch):
    """The on-disk cache on, in an empty folder of this test's."""
    monkeypatch.setenv("ORIENT_OPT_CACHE_DIR", str(tmp_path_factory.mktemp("disk_cache")))
    monkeypatch.delenv("ORIENT_OPT_CACHE", raising=False)


@pytest.fixture(scope="session")
def quick_suite_case():
    """``get(case) -> {"record", "job", "baselines"}``: a suite case at quick size,
    planned once per test session (tests/test_suite.py and tests/test_replay_suite.py
    read the same plan), with the baselines' poses captured as the planner checked them
    (``replay_hooks.capture_baselines``)."""
    import replay_hooks

    from orient_opt.suite import load_case_job, run_case
    cache = {}

    def get(case):
        key = case["job"]
        if key not in cache:
            mp = pytest.MonkeyPatch()
            try:
                captured = replay_hooks.capture_baselines(mp)
                rec = run_case(case, quick=True)
            finally:
                mp.undo()
            cache[key] = {"record": rec, "job": load_case_job(case, quick=True), "baselines": captured}
        return cache[key]

    return get
