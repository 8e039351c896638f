"""After `companion.warmup.warm` (what the companion runs before it takes a frame), whole episodes compile
nothing: no compiled kernel gains a signature while assessing, watching (the experience rows made step by
step, the SIs, the absorb) or updating the belief, on a fresh map and on one that goes out of date. Checked in
a fresh process, so that no other test has compiled the kernels first."""
import subprocess
import sys

import pytest

from tests.support import ROOT

pytest.importorskip("numba")

CODE = """
from numba.core.registry import CPUDispatcher
from companion import rollout_kernel
from companion.warmup import kernel_modules, warm
from bench.agent_bench import in_process_updates
from mission_specs import load_spec
from mission_specs.model.agent_view import AgentView
from mission_specs.model.chart import a_priori_map
from mission_specs.model.policies import spec_policies

assert rollout_kernel.compiled_path()
mods = kernel_modules()
def signatures():
    return {m.__name__ + "." + k: len(v.signatures) for m in mods for k, v in vars(m).items()
            if isinstance(v, CPUDispatcher)}
for path in ("mission_specs/demo.toml", "mission_specs/experiment1_dynamic.toml"):
    spec = load_spec(path)
    policies = spec_policies(spec)
    warm(AgentView.of(spec), policies, a_priori_map(spec, 0))
    before = signatures()
    for seed in range(3):
        in_process_updates(spec, policies, "etgoa", seed)
    grown = {k: (before.get(k, 0), n) for k, n in signatures().items() if n != before.get(k, 0)}
    print(path, grown)
    assert not grown, (path, grown)
"""


def test_episodes_after_the_warm_up_compile_nothing():
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert out.returncode == 0, out.stdout + out.stderr
