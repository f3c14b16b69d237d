"""`hctsweep compare-integrators` (the benchmark target's integrator table) on a tiny window."""

from __future__ import annotations

import pytest

from conftest import run_cli


@pytest.mark.slow
def test_compare_integrators_prints_both_integrators():
    proc = run_cli("compare-integrators", "--hct", "0.245", "--window", "0.001", "--threads", "1", check=True)
    rows = {ln.split()[0]: ln.split() for ln in proc.stdout.splitlines() if ln.startswith(("explicit", "implicit"))}
    assert set(rows) == {"explicit", "implicit"}
    assert float(rows["implicit"][1]) == pytest.approx(2.5e-6)
    assert float(rows["explicit"][1]) < 1e-7  # the explicit springs' own limit
    assert "relative difference implicit vs explicit" in proc.stdout


@pytest.mark.slow
def test_placements_print_each_offset_and_their_mean():
    proc = run_cli("compare-integrators", "--hct", "0.49", "--window", "0.002", "--threads", "1",
                   "--dt-series", "2.5e-6", "--placements", "0", "0.5", check=True)
    rows = [ln.split() for ln in proc.stdout.splitlines() if ln.startswith(" 0.49")]
    assert [r[2] for r in rows] == ["0", "0.5", "mean"]
    dp = [float(r[7]) for r in rows[:2]]
    assert dp[0] != dp[1]  # the placement moves the trajectory
    assert float(rows[2][5]) == pytest.approx(sum(dp) / 2, abs=0.006)


@pytest.mark.slow
def test_placements_and_a_comparison_use_the_means():
    proc = run_cli("compare-integrators", "--hct", "0.49", "--window", "0.001", "--threads", "1",
                   "--placements", "0", "0.5", check=True)
    out = proc.stdout
    assert out.count("-- RBC offset") == 2
    assert "explicit   mean over 2 placements" in out and "implicit   mean over 2 placements" in out
    assert "relative difference of the placement means" in out


def test_placements_refuse_an_offset_set_by_hand():
    proc = run_cli("compare-integrators", "--hct", "0.49", "--dt-series", "2.5e-6", "--placements", "0", "0.5",
                   "--set", "geometry.rbc_offset=0.25")
    assert proc.returncode != 0
    assert "--placements sets geometry.rbc_offset itself" in proc.stderr
