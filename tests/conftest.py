"""Shared helpers of every test layer (tests/unit, tests/integration, tests/workflow):
``pythonpath = ["tests"]`` in pyproject.toml makes ``from conftest import ...`` and
``from kdtree_lists import ...`` work from any sub-directory."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args, cwd=None, check=False):
    """Run ``python -m hctsweep ARGS`` in a subprocess; return CompletedProcess."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    if OPENBLAS_CORE is not None:
        env.setdefault("OPENBLAS_CORETYPE", OPENBLAS_CORE)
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


def _has_avx2() -> bool:
    try:
        with open("/proc/cpuinfo") as fh:
            return any(line.startswith("flags") and " avx2" in line for line in fh)
    except OSError:
        return False


#: OpenBLAS kernels of the workflow runs in the tests (x86-64 with AVX2; elsewhere the
#: library's own choice). The quick summary depends on them at the per-cent level: the
#: Haswell and SkylakeX (AVX-512) kernels of the same OpenBLAS give eps_M_mean 0.1739 /
#: 0.1659 at Hct 0.10 (-4.6 %), dp_ratio 1.183 / 1.198 (+1.2 %), 811 / 826 steps
#: (2026-12-21, `OPENBLAS_CORETYPE=... hctsweep run periodic --config config/quick.yaml
#: --hct 0.1`): BLAS rounding (in residual norms or the AMG's coarsest-level pinv; which
#: is not isolated) changes the solver iterates at their tolerance, and the short one-RBC
#: window amplifies it. The Haswell kernels reproduce the regression reference exactly, so
#: CI machines with AVX-512 use them too.
OPENBLAS_CORE = "Haswell" if _has_avx2() else None


def snakemake(*args, cwd):
    exe = shutil.which("snakemake") or str(Path(sys.executable).with_name("snakemake"))
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1",
               PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    if OPENBLAS_CORE is not None:
        env.setdefault("OPENBLAS_CORETYPE", OPENBLAS_CORE)
    return subprocess.run([exe, *args], cwd=cwd, capture_output=True, text=True, env=env)


@pytest.fixture(scope="session")
def root():
    return ROOT
