"""The Snakemake workflow: dry runs of the targets from the repository, lint, the rules' contract."""

from conftest import snakemake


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


def _command_rules(root):
    """(file name, rule name, body) of every rule in workflow/rules/ that runs a command
    (targets with only inputs have no shell:)."""
    import re

    for smk in (root / "workflow" / "rules").glob("*.smk"):
        for m in re.finditer(r"^( *)rule (\w+):\n(.*?)(?=^\1rule |^\S|\Z)", smk.read_text(), re.S | re.M):
            if "shell:" in m.group(3):
                yield smk.name, m.group(2), m.group(3)


def test_every_rule_has_a_log(root):
    checked = []
    for name, rule, body in _command_rules(root):
        assert "log:" in body, f"{name}: rule {rule} runs a command without log:"
        assert "threads:" in body and "resources:" in body, f"{name}: rule {rule}"
        checked.append(rule)
    assert {"shape", "rbc"} <= set(checked), checked  # (the pattern found the rules)


def test_rules_call_only_the_cli_in_their_conda_environment(root):
    assert (root / "workflow" / "envs" / "hctsweep.yaml").is_file()
    checked = []
    for name, rule, body in _command_rules(root):
        shell = body.split("shell:", 1)[1]
        assert "hctsweep " in shell and "python" not in shell, f"{name}: rule {rule}"
        assert '"../envs/hctsweep.yaml"' in body, f"{name}: rule {rule} has no conda:"
        if "--threads" in shell:  # Snakemake's threads, explicitly
            # (a benchmark whose variable is the thread count claims every core instead, so
            # that nothing runs beside it)
            claims_all = "threads: lambda wildcards: workflow.cores" in body and "--threads {wildcards.n}" in shell
            assert "--threads {threads}" in shell or claims_all, f"{name}: rule {rule}"
        checked.append(rule)
    assert {"shape", "rbc"} <= set(checked), checked  # (the pattern found the rules)


def test_lint_finds_nothing(root):
    proc = snakemake("--lint", cwd=root)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0 and "Lints for" not in out, out[-3000:]


def test_cli_scene_names_match_the_registry():
    from hctsweep.cli import SCENE_NAMES
    from hctsweep.driver.run import SCENES

    assert set(SCENE_NAMES) == set(SCENES)


def test_grid_sweep_dry_run_paths(root):
    grid = "sweep={'hct': [0.3, 0.49], 'grid': {'membrane.k_b': [2.5e-10, 5e-10], 'fluid.inner_viscosity_ratio': [1, 5]}}"
    proc = snakemake("-n", "--forceall", "--cores", "2", "--configfile", "config/quick.yaml", "--config", grid,
                     cwd=root)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    # one run per combination and Hct, under readable paths; the shape only per k_b (it does
    # not read the fluid section); one combined sweep
    for kb in ("2.5e-10", "5e-10"):
        for ivr in ("1", "5"):
            for h in ("0.30", "0.49"):
                assert f"results/runs/periodic/k_b={kb},inner_viscosity_ratio={ivr}/hct{h}.nc" in out
        assert f"results/shape/k_b={kb}/rbc_shape.nc" in out
    assert "results/summary/sweep.nc" in out and "rule combine" in out.replace("localrule", "rule")


def test_grid_sweep_refuses_bad_keys(root):
    proc = snakemake("-n", "--cores", "1", "--config", "sweep={'grid': {'membrane.k_q': [1, 2]}}", cwd=root)
    assert proc.returncode != 0 and "membrane.k_q" in proc.stdout + proc.stderr
    # a combination that breaks a cross-check is refused before anything runs
    proc = snakemake("-n", "--cores", "1", "--config", "sweep={'grid': {'geometry.spacing': [2.5e-7, 2e-6]}}",
                     cwd=root)
    assert proc.returncode != 0 and "geometry.spacing" in proc.stdout + proc.stderr


def test_benchmark_and_stress_targets_dry_run(root):
    proc = snakemake("-n", "-p", "--forceall", "--cores", "2", "benchmark", cwd=root)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    import yaml

    bench = yaml.safe_load((root / "config" / "benchmark.yaml").read_text())
    for v in bench["variants"]:
        for h in bench["hct"]:
            assert f"results/benchmark/runs/{v}/hct{h:.2f}.nc" in out
    assert "results/benchmark/benchmark.nc" in out
    assert "results/benchmark/integrators/hct0.245.txt" in out and "results/benchmark/integrators/hct0.49.txt" in out
    assert "hctsweep compare-integrators --hct 0.49 --window 0.3 --reference-set numerics.pressure=full " \
        "--threads 1" in out
    # a variant that sets workflow.rbc_scene = channel runs the channel scene; every (Δp)0
    # comes from the periodic plasma channel, one run per distinct plasma config
    runs = [ln for ln in out.splitlines() if "hctsweep run " in ln]
    channel = [ln for ln in runs if "hctsweep run channel " in ln]
    assert any(bench["variants"][v].get("workflow.rbc_scene") == "channel" for v in bench["variants"])
    assert channel and all("d0_0.50_channel" in ln for ln in channel)
    plasma = [ln for ln in runs if "hctsweep run plasma" in ln]
    assert plasma and all("hctsweep run plasma-periodic " in ln for ln in plasma)
    assert len(plasma) < len(bench["variants"])  # (variants that change only the RBC runs share one)
    assert sum("hctsweep run periodic " in ln for ln in runs) == len(bench["hct"]) * (len(bench["variants"]) - 1)
    proc = snakemake("-n", "--forceall", "--cores", "2", "stress", cwd=root)
    assert proc.returncode == 0 and "results/stress/stability_map.png" in proc.stdout + proc.stderr


def test_channel_config_runs_under_results_channel_with_the_periodic_plasma_run(root):
    proc = snakemake("-n", "-p", "--forceall", "--cores", "2", "--configfile", "config/quick.yaml",
                     "config/channel.yaml", cwd=root)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = proc.stdout
    assert "results/channel/runs/channel/hct0.49.nc" in out and "results/channel/summary/sweep.nc" in out
    assert " results/summary/sweep.nc" not in out  # the periodic sweep is left alone
    # (Δp)0 from the periodic plasma channel, under results/channel/ as well
    assert "results/channel/runs/plasma.nc" in out
    plasma = [ln for ln in out.splitlines() if "hctsweep run plasma" in ln]
    assert plasma and all("hctsweep run plasma-periodic --config-json" in ln for ln in plasma)


def test_validate_target_dry_run(root):
    """`validate` runs the channel at every sweep Hct beside the periodic sweep, and the
    benchmark's convergence variants (config/benchmark.yaml: convergence) at its Hct, each
    in the box the default target's search accepted, once per RBC placement."""
    proc = snakemake("-n", "-p", "--forceall", "--cores", "2", "validate", cwd=root)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    import yaml

    bench = yaml.safe_load((root / "config" / "benchmark.yaml").read_text())
    assert bench["convergence"] and set(bench["convergence"]) <= set(bench["variants"])
    for h in (0.10, 0.20, 0.30, 0.40, 0.49):
        assert f"results/runs/channel/hct{h:.2f}.nc" in out and f"results/runs/periodic/hct{h:.2f}.nc" in out
    assert len(bench["placements"]) >= 2
    for v in ["production"] + bench["convergence"]:
        for o in bench["placements"]:
            assert f"results/validation/placement/{v}/o{float(o):g}/sweep.nc" in out
            assert ("--box-hct-of results/runs/periodic/hct0.30.nc --config-json" in out
                    and f"--set geometry.rbc_offset={float(o):g} " in out)
    assert "results/benchmark/summary/" not in out  # the convergence table no longer needs the searched variants
    assert "hctsweep compare-scenes results/validation/periodic_sweep.nc results/validation/channel_sweep.nc" in out
    assert '"window": "time"' in out  # the channel's summary averages over t/T0 in [t_start, t_end]
    for f in ("scenes", "convergence"):
        for ext in ("nc", "md", "png"):
            assert f"results/validation/{f}.{ext}" in out
    # one configuration only: a sweep.grid is refused with a message
    proc = snakemake("-n", "--cores", "1", "validate", "--config", "sweep={'grid': {'membrane.k_b': [5e-10, 1e-9]}}",
                     cwd=root)
    assert proc.returncode != 0 and "validate: runs without sweep.grid" in proc.stdout + proc.stderr
