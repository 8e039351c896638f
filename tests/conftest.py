"""Fixtures for the whole suite; the helpers they use live in tests/support."""
import pytest

from tests.support.e2e import FeedWatch, MavGcs, Procs
from tests.support.feed import endpoint, router, sessions  # noqa: F401  (fixtures)
from tests.support.sitl import Sitl
from tests.support.specs import isolated_cache, spec_factory  # noqa: F401  (fixtures)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    setattr(item, f"rep_{rep.when}", rep)


@pytest.fixture
def procs(request, tmp_path):
    """Procs for this test; every process is stopped at teardown, and their output shown if the test failed."""
    p = Procs(tmp_path)
    yield p
    failed = getattr(request.node, "rep_call", None) is not None and request.node.rep_call.failed
    p.close()
    if failed:
        print(p.outputs())


@pytest.fixture
def mavgcs():
    """Factory: mavgcs(port) -> a pymavlink GCS listening there; all closed at teardown."""
    made = []

    def make(port: int) -> MavGcs:
        g = MavGcs(port)
        made.append(g)
        return g
    yield make
    for g in made:
        g.close()


@pytest.fixture
def feedwatch():
    """Factory: feedwatch(config) -> a FeedWatch (zenoh session); all closed at teardown, before exit."""
    made = []

    def make(config) -> FeedWatch:
        w = FeedWatch(config)
        made.append(w)
        return w
    yield make
    for w in reversed(made):
        w.close()


@pytest.fixture
def sitl(tmp_path):
    """Factory: sitl(spec, *cli_args, sysid=..., key=...) -> a running, ready Sitl; all stopped afterwards."""
    started = []

    def start(*args, ready=True, **kw):
        s = Sitl(tmp_path, *args, **kw)
        started.append(s)
        return s.ready() if ready else s

    yield start
    for s in started:
        s.stop()

