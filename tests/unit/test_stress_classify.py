"""The stress map's classification of a guard's message (the stress runs:
tests/integration/test_stress.py)."""

from hctsweep.analysis.stress import classify


def test_guard_names():
    assert classify("step 3, t = 1e-6 s: CFL exceeded, particle 4 moved") == "cfl"
    assert classify("membrane strain +0.3 of RBC 0") == "strain"
    assert classify("number-density collapse: 1 pressure unknown(s)") == "density-collapse"
    assert classify("time step collapsed to 1e-12 s") == "dt-collapse"
    assert classify("something new") == "other"
