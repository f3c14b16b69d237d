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
