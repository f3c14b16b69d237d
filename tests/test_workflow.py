"""The Snakemake workflow: dry run of the default target from the repository."""

import os
import shutil
import subprocess
import sys
from pathlib import Path



def snakemake(*args, cwd):
    exe = shutil.which("snakemake") or str(Path(sys.executable).with_name("snakemake"))
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1",
               PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    return subprocess.run([exe, *args], cwd=cwd, capture_output=True, text=True, env=env)


def test_dry_run_of_default_target(root):
    proc = snakemake("-n", "--cores", "2", cwd=root)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    # the whole DAG, whatever results/ already holds
    proc = snakemake("-n", "--cores", "2", "--forceall", "--quiet", "rules", cwd=root)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = proc.stdout + proc.stderr
    for rule in ("shape", "all"):
        assert rule in out


def test_invalid_config_stops_the_workflow(root, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("geometry:\n  spacing: -1.0\n")
    proc = snakemake("-n", "--cores", "1", "--configfile", str(bad), cwd=root)
    assert proc.returncode != 0
    assert "geometry.spacing" in proc.stdout + proc.stderr


def test_every_rule_has_a_log(root):
    for smk in (root / "workflow" / "rules").glob("*.smk"):
        text = smk.read_text()
        n_rules = text.count("\nrule ") + text.startswith("rule ")
        assert text.count("    log:") >= n_rules, f"{smk.name}: a rule without log:"


def test_cli_scene_names_match_the_registry():
    from hctsweep.cli import SCENE_NAMES
    from hctsweep.run import SCENES

    assert set(SCENE_NAMES) == set(SCENES)
