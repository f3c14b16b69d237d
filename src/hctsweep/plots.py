"""Figures, drawn from datasets on disk only (never from solver state).

Each function takes dataset path(s) and an output path, and writes the figure atomically.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

from .io import atomic_path  # noqa: E402

__all__ = ["plot_shape_relaxation", "plot_plasma"]

UM = 1e6


def _save(fig, out):
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=150, bbox_inches="tight", format=str(out).rsplit(".", 1)[-1])
    plt.close(fig)


def plot_shape_relaxation(shape_nc, out) -> None:
    """The Appendix's Fig. 13: initial circle, relaxed biconcave shape, energy history."""
    with xr.open_dataset(shape_nc) as ds:
        x, y = ds.x.values, ds.y.values
        xi, yi = ds.x_initial.values, ds.y_initial.values
        energy, fres = ds.energy.values, ds.force_residual.values
        if "record_time" in ds:
            t, tlabel = ds.record_time.values * 1e3, "time of Eq. 9, t [ms]"
        else:
            t, tlabel = ds.record_step.values, "L-BFGS/BFGS iteration"
        a = ds.attrs
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(10, 4.2), gridspec_kw=dict(width_ratios=[1, 1.4]))
    close = lambda v: np.append(v, v[:1])  # noqa: E731
    ax0.plot(close(xi) * UM, close(yi) * UM, "o-", ms=2.5, lw=0.8, color="0.6", label="initial circle (Φ 6.0 µm)")
    ax0.plot(close(x) * UM, close(y) * UM, "o-", ms=2.5, lw=1.2, color="C3", label="relaxed shape")
    ax0.annotate("", xy=(-a["w0"] / 2 * UM, 0), xytext=(a["w0"] / 2 * UM, 0),
                 arrowprops=dict(arrowstyle="<->", color="k", lw=0.8))
    ax0.text(x.max() * UM + 0.15, 0, f"w0 = {a['w0'] * UM:.2f} µm", ha="left", va="center", fontsize=8)
    ax0.text(0, y.max() * UM + 0.2, f"h0 = {a['h0'] * UM:.2f} µm", ha="center", va="bottom", fontsize=8)
    ax0.set_aspect("equal")
    ax0.set_xlabel("x [µm]")
    ax0.set_ylabel("y [µm]")
    ax0.set_ylim(-4.9, 5.2)
    ax0.set_xlim(-3.3, 5.2)
    ax0.legend(loc="lower center", fontsize=7, frameon=False, bbox_to_anchor=(0.5, -0.02))
    ax0.set_title("RBC shape (76 membrane particles)", fontsize=10)
    ax1.semilogy(t, energy, color="C0", label="E + Γs [N·m]")
    ax1.set_xlabel(tlabel)
    ax1.set_ylabel("membrane energy E + Γs [N·m]", color="C0")
    ax2 = ax1.twinx()
    ax2.semilogy(t, fres, color="C1", lw=0.8, label="max |F_i| [N]")
    ax2.set_ylabel("force residual max |F_i| [N]", color="C1")
    ax1.set_title(f"relaxation ({a['method']}): {a['steps']} steps, area {a['area'] / a['s0'] * 100:.2f} % of s0",
                  fontsize=10)
    fig.tight_layout()
    _save(fig, out)


def plot_plasma(run_nc, out) -> None:
    """Plasma verification: Δp(t) against plane Poiseuille, and the middle-part profile."""
    with xr.open_dataset(run_nc) as ds:
        t = ds.t_T0.values
        dp = ds.dp.values
        dp0 = ds.attrs["dp0_poiseuille"]
        y = ds.y.values
        n_win = max(1, min(5, t.size // 4))
        prof = ds.u_profile.values[-n_win:].mean(axis=0)
        ua = ds.u_poiseuille.values
        a = ds.attrs
        u0 = float(np.sum(ua) / ua.size) if ua.size else 1.0
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(10, 4))
    ax0.plot(t, dp / dp0, color="C0", label="simulation")
    ax0.axhline(1.0, color="k", lw=0.8, ls="--", label=f"plane Poiseuille, {dp0:.1f} Pa")
    ax0.set_xlabel("t / T0")
    ax0.set_ylabel("Δp / (12 µ u0 (L/3) / D²)")
    ax0.set_ylim(0.8, 1.2)
    ax0.legend(frameon=False)
    ax0.set_title(f"{a['scene']}: Δp = {a['dp_final']:.2f} Pa ({a['dp_error'] * 100:+.2f} %)", fontsize=10)
    ax1.plot(ua / u0, y * UM, "k--", lw=0.8, label="Poiseuille")
    ax1.plot(prof / u0, y * UM, "o", ms=3, color="C3", label="simulation (middle third)")
    ax1.set_xlabel("u / u0")
    ax1.set_ylabel("y [µm]")
    ax1.legend(frameon=False, loc="center left")
    ax1.set_title(f"profile: relative L2 error {a['profile_l2_error'] * 100:.2f} %", fontsize=10)
    fig.tight_layout()
    _save(fig, out)
