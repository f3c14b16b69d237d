"""Checkpoints change nothing: the run without checkpoints, the run writing them and the run
killed with SIGKILL and resumed give bit-identical datasets."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr

from hctsweep.driver.checkpoint import CHECKPOINT_FORMAT

from conftest import ROOT, run_cli

#: every test here runs the CLI or the workflow for more than a few seconds
pytestmark = pytest.mark.slow

SETS = ["geometry.spacing=0.5e-6", "membrane.n_particles=38", "membrane.rest_length=0.5e-6", "membrane.k_l=1.0e-7",
        "membrane.k_b=2.5e-10", "analysis.t_start=0.1", "analysis.t_end=0.3", "output.checkpoint_interval=0.01",
        "output.snapshot_interval=0.01"]
T_END = "0.05"  # 61 steps; checkpoints at t/T0 = 0.01 ... 0.04, the hierarchy 3, 6, 8, 10 steps old
ARGS = ["run", "periodic", "--hct", "0.49", "--t-end", T_END] + [a for s in SETS for a in ("--set", s)]
#: attributes holding wall times (or rates derived from them): the only ones allowed to differ
WALL_ATTRS = {"wall_time", "diagnostics_time", "snapshot_wall_time", "fluid_particle_steps_per_s", "ms_per_step"}


def _assert_same(ref, path):
    with xr.open_dataset(ref) as a, xr.open_dataset(path) as b:
        assert a.sizes == b.sizes
        assert set(a.variables) == set(b.variables)
        for v in a.variables:
            np.testing.assert_array_equal(a[v].values, b[v].values, err_msg=f"{path.name}: {v}")
        for k in set(a.attrs) | set(b.attrs):
            if k not in WALL_ATTRS:
                assert k in a.attrs and k in b.attrs, k
                x, y = a.attrs[k], b.attrs[k]
                same = x == y if isinstance(x, str) else np.array_equal(x, y, equal_nan=True)
                assert same, f"{path.name}: attribute {k}"


def _meta(ckpt) -> dict:
    with np.load(ckpt, allow_pickle=False) as z:
        return json.loads(str(z["meta"]))


def test_checkpoints_and_sigkill_resume_give_the_run_without_checkpoints(tmp_path):
    ref = tmp_path / "ref.nc"
    run_cli(*ARGS, "--out", ref, check=True)

    # writing checkpoints changes nothing
    ck = tmp_path / "ck.nc"
    run_cli(*ARGS, "--out", ck, "--checkpoint", tmp_path / "ck.ckpt", check=True)
    assert not (tmp_path / "ck.ckpt").exists()  # removed once the dataset is written
    _assert_same(ref, ck)

    # killed right after a checkpoint (between two hierarchy rebuilds), then resumed
    out, ckpt = tmp_path / "run.nc", tmp_path / "run.ckpt"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-m", "hctsweep", *ARGS, "--out", str(out), "--checkpoint", str(ckpt)],
                            cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while not ckpt.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.005)
    assert ckpt.exists(), "no checkpoint appeared"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the run ended before the kill"
    assert not out.exists()  # an interrupted run leaves no file that looks complete
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".run.nc")]  # nor a temp file of the dataset
    meta = _meta(ckpt)
    # the resume has to restore a hierarchy in use, not one the next step rebuilds anyway
    assert 0 < meta["sim"]["since_rebuild"] < 10, meta["sim"]["since_rebuild"]
    done = run_cli(*ARGS, "--out", out, "--checkpoint", ckpt, "--resume", check=True)
    assert "resumed from" in done.stderr
    _assert_same(ref, out)


def test_resume_refuses_a_foreign_or_broken_checkpoint(tmp_path):
    from hctsweep.config import load_config
    from hctsweep.driver.run import run_scene

    ckpt = tmp_path / "c.ckpt"
    # run_scene leaves its checkpoint (run_and_write removes it after writing the dataset)
    run_scene(load_config(overrides=SETS), "periodic", hct=0.49, t_end=0.015, checkpoint=ckpt)
    assert ckpt.exists()
    with np.load(ckpt, allow_pickle=False) as z:  # explicit arrays, no pickled objects
        arrays = {k: z[k] for k in z.files}
    assert all(a.dtype != object for a in arrays.values())
    meta = json.loads(str(arrays["meta"]))
    assert meta["format"] == CHECKPOINT_FORMAT == 4 and meta["scene"] == "periodic" and meta["hct"] == 0.49
    p = run_cli(*ARGS, "--set", "fluid.inner_viscosity_ratio=2", "--out", tmp_path / "b.nc", "--checkpoint", ckpt,
                "--resume")
    assert p.returncode == 2 and "another config" in p.stderr
    p = run_cli(*ARGS, "--hct", "0.4", "--out", tmp_path / "b.nc", "--checkpoint", ckpt, "--resume")
    assert p.returncode == 2 and "another hct" in p.stderr
    old = tmp_path / "old.ckpt"
    with open(old, "wb") as fh:
        np.savez(fh, **dict(arrays, meta=np.array(json.dumps(dict(meta, format=1)))))
    p = run_cli(*ARGS, "--out", tmp_path / "b.nc", "--checkpoint", old, "--resume")
    assert p.returncode == 2 and "format version 1" in p.stderr
    with open(old, "wb") as fh:
        np.savez(fh, **dict(arrays, meta=np.array(json.dumps(dict(meta, version="0.0.0")))))
    p = run_cli(*ARGS, "--out", tmp_path / "b.nc", "--checkpoint", old, "--resume")
    assert p.returncode == 2 and "written by hctsweep 0.0.0" in p.stderr
    ckpt.write_bytes(b"not a checkpoint")
    p = run_cli(*ARGS, "--out", tmp_path / "b.nc", "--checkpoint", ckpt, "--resume")
    assert p.returncode == 2 and "unreadable" in p.stderr
    assert not (tmp_path / "b.nc").exists()
