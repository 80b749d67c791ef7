"""pytest's options and the shared fixtures; the helpers themselves live in tests/helpers/.

``--runslow`` runs the bigger variants of the randomised tests (marked ``slow``).
"""

from __future__ import annotations

import pytest

from tests.helpers.plans import plan_verified, puma_problem


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False, help="also run tests marked slow")


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: a bigger variant of a randomised test; runs with --runslow or -m slow")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow") or "slow" in (config.getoption("-m") or ""):
        return
    skip = pytest.mark.skip(reason="slow: run with --runslow or -m slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope="module", autouse=True)
def _services_keep_plans_in_a_temporary_folder(tmp_path_factory):
    """The service keeps its plans in the user's data directory by default: never the tests'.
    XDG_DATA_HOME (one folder per module) reaches the services started as processes, which
    drop every OCQS_* variable of the tests' environment."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("XDG_DATA_HOME", str(tmp_path_factory.mktemp("xdg-data")))
        yield


@pytest.fixture(autouse=True)
def _apps_keep_plans_in_a_temporary_folder(tmp_path_factory, monkeypatch):
    """One OCQS_DATA_DIR per test for the apps made in-process (``Settings()`` reads it)."""
    monkeypatch.setenv("OCQS_DATA_DIR", str(tmp_path_factory.mktemp("ocqs-data")))


@pytest.fixture(scope="session")
def puma_plans():
    """The report's case planned once per (mode, search) and shared: planning with the
    search takes about a second. Each plan has been through the verifier gate."""
    cache = {}

    def get(mode="constrained", search=True):
        key = (mode, search)
        if key not in cache:
            cache[key] = plan_verified(puma_problem(mode, search))
        return cache[key]

    return get


@pytest.fixture
def puma():
    """A fresh Problem of the report's case (constrained mode, search on)."""
    return puma_problem()


@pytest.fixture(scope="module")
def browser():
    """A headless Debian chromium (Playwright) for the browser tests of one module. Not for
    the session: Playwright's sync API keeps an event loop running in the main thread while
    it lives, and the asyncio tests of later modules (test_server, test_viewer) cannot run
    their own then (a clean-clone CI run showed it)."""
    from tests.helpers.browser import chromium

    with chromium() as b:
        yield b
