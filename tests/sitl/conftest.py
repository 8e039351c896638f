import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # sitl_harness, whatever pytest's import mode

from sitl_harness import Sitl  # noqa: E402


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
