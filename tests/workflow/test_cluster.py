"""The workflow under a cluster executor: Snakemake's cluster-generic executor with a local
submit script (profiles/local-cluster), on the quick configuration with one Hct."""

from __future__ import annotations

import shutil

import pytest

from conftest import snakemake

pytest.importorskip("snakemake_executor_plugin_cluster_generic")

#: the quick workflow through the executor: minutes
pytestmark = pytest.mark.slow


def test_quick_workflow_runs_through_the_cluster_generic_executor(root, tmp_path):
    for item in ("Snakefile", "workflow", "config", "profiles"):
        src = root / item
        (shutil.copytree if src.is_dir() else shutil.copy)(src, tmp_path / item)
    proc = snakemake("--profile", "profiles/local-cluster", "--configfile", "config/quick.yaml",
                     "--config", "sweep={'hct': [0.49]}", cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert (tmp_path / "results" / "summary" / "sweep.nc").exists()
    assert (tmp_path / "results" / "figures" / "fig12_dp_vs_hct.png").exists()
    submitted = (tmp_path / ".snakemake" / "local-cluster" / "submitted.txt").read_text().splitlines()
    # every job went through the submit script, with the rule's resources
    assert len(submitted) >= 10
    assert any("mem_mb=2000 runtime=60" in line for line in submitted)  # the rbc rule
