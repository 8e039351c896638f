"""An experiment starts its workers before matplotlib and scipy.stats are imported: the command's own
imports must not pull them in (they cost 2 s of one core that the workers would otherwise wait for)."""
import subprocess
import sys


def test_the_experiment_command_imports_neither_matplotlib_nor_scipy_stats():
    code = ("import sys, etgoa.commands.experiment\n"
            "print(sorted(m for m in sys.modules if m.startswith(('matplotlib', 'scipy.stats'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out
