import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args, cwd=None, check=False):
    """Run ``python -m hctsweep ARGS`` in a subprocess; return CompletedProcess."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-m", "hctsweep", *map(str, args)], cwd=cwd or ROOT,
                          capture_output=True, text=True, env=env)
    if check and proc.returncode != 0:
        raise AssertionError(f"hctsweep {' '.join(map(str, args))} failed ({proc.returncode}):\n{proc.stderr}")
    return proc


def record_calls(obj, name):
    """Wrap the method ``obj.name`` so that every call appends ``(args, result)`` to the
    returned list (the method itself still runs)."""
    calls = []
    method = getattr(obj, name)

    def wrapper(*args):
        out = method(*args)
        calls.append((args, out))
        return out

    setattr(obj, name, wrapper)
    return calls


@pytest.fixture(scope="session")
def root():
    return ROOT
