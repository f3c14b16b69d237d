"""Checkpoints: a run killed with SIGKILL and resumed repeats the uninterrupted run exactly."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import xarray as xr

from conftest import ROOT, run_cli

SETS = ["geometry.spacing=0.5e-6", "membrane.n_particles=38", "membrane.rest_length=0.5e-6", "membrane.k_l=1.0e-7",
        "membrane.k_b=2.5e-10", "analysis.t_start=0.1", "analysis.t_end=0.3", "output.checkpoint_interval=0.05",
        "output.snapshot_interval=0.1"]
ARGS = ["run", "periodic", "--hct", "0.49"] + [a for s in SETS for a in ("--set", s)]
COMPARED = ("eps_M", "dp", "F_total", "F_pressure", "F_viscous", "rbc_x", "rbc_y", "px", "pu", "pp", "dt")


def test_sigkill_and_resume_gives_the_uninterrupted_run(tmp_path):
    ref = tmp_path / "ref.nc"
    run_cli(*ARGS, "--out", ref, "--checkpoint", tmp_path / "ref.ckpt", check=True)
    assert not (tmp_path / "ref.ckpt").exists()  # removed once the dataset is written

    out, ckpt = tmp_path / "run.nc", tmp_path / "run.ckpt"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-m", "hctsweep", *ARGS, "--out", str(out), "--checkpoint", str(ckpt)],
                            cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while not ckpt.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert ckpt.exists(), "no checkpoint appeared"
    time.sleep(0.3)  # let it run past the checkpoint before the kill
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not out.exists()  # an interrupted run leaves no file that looks complete
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".run.nc")]  # nor a temp file... of the dataset
    done = run_cli(*ARGS, "--out", out, "--checkpoint", ckpt, "--resume", check=True)
    assert "resumed from" in done.stderr
    with xr.open_dataset(ref) as a, xr.open_dataset(out) as b:
        assert a.sizes == b.sizes
        for v in COMPARED:
            np.testing.assert_array_equal(a[v].values, b[v].values, err_msg=v)
        assert a.attrs["steps"] == b.attrs["steps"]


def test_resume_refuses_a_foreign_or_broken_checkpoint(tmp_path):
    from hctsweep.config import load_config
    from hctsweep.run import run_scene

    ckpt = tmp_path / "c.ckpt"
    # run_scene leaves its checkpoint (run_and_write removes it after writing the dataset)
    run_scene(load_config(overrides=SETS), "periodic", hct=0.49, t_end=0.06, checkpoint=ckpt)
    assert ckpt.exists()
    p = run_cli(*ARGS, "--set", "fluid.inner_viscosity_ratio=2", "--out", tmp_path / "b.nc", "--checkpoint", ckpt,
                "--resume")
    assert p.returncode == 2 and "another config" in p.stderr
    p = run_cli(*ARGS, "--hct", "0.4", "--out", tmp_path / "b.nc", "--checkpoint", ckpt, "--resume")
    assert p.returncode == 2 and "another hct" in p.stderr
    ckpt.write_bytes(b"not a pickle")
    p = run_cli(*ARGS, "--out", tmp_path / "b.nc", "--checkpoint", ckpt, "--resume")
    assert p.returncode == 2 and "unreadable" in p.stderr
    assert not (tmp_path / "b.nc").exists()
