import numpy as np
import pytest

from hctsweep.physics.pries import eta45, relative_viscosity


def test_values_at_9_um():
    # docs/method.md#pries-1992 (to 6e-4): 1.044, 1.097, 1.162, 1.246, 1.344 for H = 0.10 ... 0.49 at D = 9 um
    got = relative_viscosity(9.0, [0.10, 0.20, 0.30, 0.40, 0.49])
    np.testing.assert_allclose(got, [1.044, 1.097, 1.162, 1.246, 1.344], atol=6e-4)


def test_limits():
    assert relative_viscosity(9.0, 0.0) == pytest.approx(1.0)
    assert relative_viscosity(9.0, 0.45) == pytest.approx(eta45(9.0))
    assert relative_viscosity(100.0, 0.45) == pytest.approx(eta45(100.0))
    assert np.all(np.diff(relative_viscosity(9.0, np.linspace(0, 0.9, 10))) > 0)
    with pytest.raises(ValueError):
        relative_viscosity(9.0, 1.0)
