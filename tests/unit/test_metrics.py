"""Metrics of RBC runs (Eq. 8 force RMS, middle-part means, block-averaged SEM, time
means) and the scene comparison table (the run datasets and the sweep reduction through
the CLI: tests/integration/test_summary.py)."""

from __future__ import annotations

import numpy as np
import pytest

from hctsweep.analysis import metrics


# ----------------------------------------------------------------------------- metrics
def test_force_rms_of_uniform_normal_load_on_a_circle():
    # a pressure jump dp on a circle: the force per particle is dp * l_i along the normal,
    # so f = dp everywhere and the RMS is dp (any node count, any radius)
    n, r, dp = 40, 3e-6, 7.0
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    x, y = r * np.cos(a), r * np.sin(a)
    ln = metrics.membrane_lengths(x, y)
    assert ln == pytest.approx(np.full(n, 2 * r * np.sin(np.pi / n)), rel=1e-12)
    f = metrics.force_rms(dp * ln * np.cos(a), dp * ln * np.sin(a), x, y)
    assert f == pytest.approx(dp, rel=1e-12)
    # length weighting: doubling the load on half the ring gives sqrt((1 + 4) / 2) dp
    w = np.where(np.arange(n) < n // 2, 1.0, 2.0)
    assert metrics.force_rms(w * dp * ln, 0 * x, x, y) == pytest.approx(dp * np.sqrt(2.5), rel=1e-12)


def test_middle_mean_ignores_rbcs_outside_and_gives_nan_without_any():
    v = np.array([[1.0, 3.0, 100.0], [2.0, 2.0, 2.0]])
    m = np.array([[1, 1, 0], [0, 0, 0]])
    out = metrics.middle_mean(v, m)
    assert out[0] == 2.0 and np.isnan(out[1])


def test_block_sem_white_noise_and_correlated_series():
    rng = np.random.default_rng(1)
    x = rng.normal(size=4096)
    naive = x.std(ddof=1) / np.sqrt(x.size)
    assert metrics.block_sem(x) == pytest.approx(naive, rel=0.35)
    # AR(1) with phi = 0.9: the true SEM is sqrt((1+phi)/(1-phi)) = 4.4 x the naive one
    phi = 0.9
    y = np.empty_like(x)
    y[0] = x[0]
    for i in range(1, x.size):
        y[i] = phi * y[i - 1] + x[i]
    ratio = metrics.block_sem(y) / (y.std(ddof=1) / np.sqrt(y.size))
    assert 2.5 < ratio < 6.0
    assert np.isnan(metrics.block_sem([1.0]))


def test_time_mean_window():
    t = np.linspace(0, 3, 301)
    x = np.where(t < 1, 100.0, 2.0)
    mean, sem, n = metrics.time_mean(t, x, 1.0, 3.0)
    assert mean == 2.0 and sem == 0.0 and n == 201
