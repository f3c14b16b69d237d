"""Figures, drawn from datasets on disk only (never from solver state).

Each function takes dataset path(s) and an output path, and writes the figure atomically.
"""

from __future__ import annotations

import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

from ..io.netcdf import atomic_path  # noqa: E402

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


# ------------------------------------------------------------------------ the sweep figures
def _open_runs(run_ncs):
    runs = []
    for p in run_ncs:
        ds = xr.open_dataset(p)
        ds.load()
        ds.close()
        runs.append(ds)
    runs.sort(key=lambda d: d.attrs["hct"])
    return runs


HD_LABEL = "discharge hematocrit $H_D$ (measured) [-]"


def _gap_um(sweep: xr.Dataset) -> float:
    """The plate gap D in µm of a sweep dataset (from its run config)."""
    return float(json.loads(sweep.attrs["run_config"])["geometry"]["gap"]) * UM


def _measured_hd(s: xr.Dataset):
    """(H_D, its SEM, attributes, D in µm) of a sweep dataset: the x axis of the H_D figures."""
    return s.hct_discharge.values, s.hct_discharge_sem.values, dict(s.attrs), _gap_um(s)


def plot_fahraeus(sweep_nc, out) -> None:
    """H_T/H_D against H_D (measured per run) with the Pries et al. (1990) in-vitro relation."""
    from ..physics.pries import tube_discharge_ratio

    with xr.open_dataset(sweep_nc) as s:
        hd, hd_se, a, gap_um = _measured_hd(s)
        ht, ht_se = s.hct_tube.values, s.hct_tube_sem.values
    q = ht / hd
    q_se = q * np.hypot(hd_se / hd, ht_se / ht)
    hh = np.linspace(0.01, 0.6, 119)
    fig, ax = plt.subplots(figsize=(5, 3.8))
    ax.plot(hh, tube_discharge_ratio(gap_um, hh), ":", color="k",
            label=f"Pries et al. 1990 (in vitro tube, D = {gap_um:g} µm)")
    ax.errorbar(hd, q, xerr=hd_se, yerr=q_se, marker="o", capsize=3, label=f"hctsweep ({a.get('scene', '')})")
    ax.axhline(1.0, color="0.6", lw=0.8)
    ax.set_xlabel(HD_LABEL)
    ax.set_ylabel(r"$H_T/H_D$ [-]")
    ax.set_title("Fåhræus effect: tube over discharge hematocrit", fontsize=9)
    ax.set_ylim(0, 1.1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, out)


def _series(sweep_nc, also):
    """[(label, dataset)] of the main sweep and the ``also`` ones ({label: path}); the labels
    name the fluid and membrane values in which a series differs from the main one."""
    def load(path):
        with xr.open_dataset(path) as ds:
            return ds.load()

    main = load(sweep_nc)
    if not also:
        return [("hctsweep", main)]
    base = json.loads(main.attrs["run_config"])
    out = [("hctsweep, printed constants", main)]
    for label, path in also.items():
        ds = load(path)
        cfg = json.loads(ds.attrs["run_config"])
        diff = [f"{k}={v:g}" for sec in ("fluid", "membrane") for k, v in cfg[sec].items()
                if isinstance(v, (int, float)) and v != base[sec].get(k)]
        out.append((f"hctsweep, {label}" + (f" ({', '.join(diff)})" if diff else ""), ds))
    return out


def plot_eps_vs_hct(sweep_nc, out, also=None) -> None:
    """Fig. 7: mean deformation index ε̄_M against Hct (error bars: block-averaged SEM);
    ``also``: more labelled sweeps ({label: path}) drawn beside it."""
    series = _series(sweep_nc, also)
    a = series[0][1].attrs
    fig, ax = plt.subplots(figsize=(5, 3.8))
    for (label, s), m in zip(series, "osd^v"):
        ax.errorbar(s.hct_discharge.values, s.eps_M_mean.values, yerr=s.eps_M_mean_sem.values, marker=m, capsize=3,
                    label=label)
    ax.set_xlabel(HD_LABEL)
    ax.set_ylabel(r"mean deformation index $\bar\varepsilon_M$ [-]")
    ax.set_title(f"Fig. 7: RBC deformation vs Hct (t/T0 in [{a['t_start']:g}, {a['t_end']:g}])", fontsize=9)
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, out)


def plot_force_vs_hct(sweep_nc, out) -> None:
    """Fig. 9: RMS fluid force on the membrane (pressure, viscous, total), F l0²/k_l, vs Hct."""
    with xr.open_dataset(sweep_nc) as s:
        h = s.hct_discharge.values
        parts = {k: (s[f"F_{k}"].values, s[f"F_{k}_sem"].values) for k in ("total", "pressure", "viscous")}
        a = s.attrs
    fig, ax = plt.subplots(figsize=(5, 3.8))
    for (k, (v, se)), m in zip(parts.items(), ("o", "s", "^")):
        ax.errorbar(h, v, yerr=se, marker=m, capsize=3, label=k)
    ax.set_xlabel(HD_LABEL)
    ax.set_ylabel(r"fluid force $F\,l_0^2/k_l$ [-] (Eq. 8 RMS)")
    ax.set_title(f"Fig. 9: fluid force on the membrane vs Hct (t/T0 in [{a['t_start']:g}, {a['t_end']:g}])",
                 fontsize=9)
    ax.set_ylim(bottom=0)
    ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, out)


def plot_dp_vs_hct(sweep_nc, out, also=None) -> None:
    """Fig. 12: Δp/Δp0 vs Hct with the Pries (1992) curve and the paper's endpoints;
    ``also``: more labelled sweeps ({label: path}) drawn beside it."""
    from ..physics.pries import relative_viscosity
    from .summary import PAPER_DP_RATIO

    series = _series(sweep_nc, also)
    _, _, a, gap_um = _measured_hd(series[0][1])
    hh = np.linspace(0.0, 0.6, 121)
    fig, ax = plt.subplots(figsize=(5, 3.8))
    ax.plot(hh, [relative_viscosity(gap_um, x) for x in hh], ":", color="k",
            label=f"Pries et al. 1992 (in vitro, D = {gap_um:g} µm)")
    for (label, s), m in zip(series, "osd^v"):
        h, hse, _, _ = _measured_hd(s)
        ax.errorbar(h, s.dp_ratio.values, xerr=hse, yerr=s.dp_ratio_sem.values, marker=m, capsize=3,
                    label=f"{label} (at its measured H_D)")
    ax.plot(list(PAPER_DP_RATIO), list(PAPER_DP_RATIO.values()), "x", color="C3", ms=8,
            label="Tsubota et al. 2006 (reported, at its inflow Hct)")
    ax.set_xlabel(HD_LABEL)
    ax.set_ylabel(r"pressure drop $\overline{\Delta p}/(\Delta p)_0$ [-]")
    ax.set_title(f"Fig. 12: apparent pressure drop vs H_D ((Δp)0 = {a['dp0']:.4g} Pa)", fontsize=9)
    ax.grid(alpha=0.3)
    if also:  # below the axes, clear of the points
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), frameon=False)
    else:
        ax.legend(fontsize=8, loc="upper left")
    _save(fig, out)


def plot_time_series(run_ncs, sweep_nc, out, what: str) -> None:
    """Fig. 6 (``what = eps``: ε_M(t)) or Fig. 11 (``dp``: Δp(t)/(Δp)0) per Hct."""
    runs = _open_runs(run_ncs)
    with xr.open_dataset(sweep_nc) as s:
        dp0 = float(s.attrs["dp0"])
        win = {round(float(h), 6): (float(a), float(b)) for h, a, b in
               zip(s.hct.values, s.window_start.values, s.window_end.values)}
    fig, ax = plt.subplots(figsize=(6, 3.8))
    for k, ds in enumerate(runs):
        y = ds.eps_M.values if what == "eps" else ds.dp.values / dp0
        t = ds.t_T0.values
        ax.plot(t, y, lw=0.8, color=f"C{k}", alpha=0.6)
        a, b = win.get(round(float(ds.attrs["hct"]), 6), (np.nan, np.nan))
        w = (t >= a) & (t <= b)
        ax.plot(t[w], y[w], lw=2.5, color=f"C{k}", label=f"Hct {ds.attrs['hct']:.2f}")
    ax.set_xlabel(r"$t/T_0$ [-]")
    if what == "eps":
        ax.set_ylabel(r"deformation index $\varepsilon_M$ [-]")
        ax.set_title("Fig. 6: mean deformation index of the RBCs (thick: averaging window)", fontsize=9)
    else:
        ax.set_ylabel(r"pressure drop $\Delta p/(\Delta p)_0$ [-]")
        ax.set_title("Fig. 11: pressure drop over the middle part (thick: averaging window)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    _save(fig, out)


def plot_profiles(run_ncs, sweep_nc, out, hcts=(0.10, 0.30, 0.49)) -> None:
    """Fig. 10: axial velocity of plasma and inner fluid vs y, time-averaged over the window."""
    runs = [d for d in _open_runs(run_ncs) if any(abs(d.attrs["hct"] - h) < 1e-6 for h in hcts)] or \
        _open_runs(run_ncs)
    with xr.open_dataset(sweep_nc) as sw:
        windows = (sw.hct.values.copy(), sw.window_start.values.copy(), sw.window_end.values.copy())
    fig, ax = plt.subplots(figsize=(5, 3.8))
    for k, ds in enumerate(runs):
        cfg = json.loads(ds.attrs["config"])
        u0 = cfg["fluid"]["inlet_velocity"]
        k_h = int(np.argmin(np.abs(windows[0] - ds.attrs["hct"])))
        a0, a1 = float(windows[1][k_h]), float(windows[2][k_h])
        sel = (ds.t_T0 >= a0 - 1e-9) & (ds.t_T0 <= a1 + 1e-9)
        yy = ds.y.values * UM
        for var, ls, lab in (("u_profile_plasma", "-", "plasma"), ("u_profile_inner", "--", "inner fluid")):
            prof = ds[var].where(sel, drop=True)
            # rows without particles of that kind are 0 in a record; average over records that have them
            has = (prof != 0).sum("time")
            mean = (prof.sum("time") / has.where(has > 0)).values / u0
            ok = np.isfinite(mean)
            ax.plot(mean[ok], yy[ok], ls, color=f"C{k}", label=f"{lab}, Hct {ds.attrs['hct']:.2f}")
    ax.plot(ds.u_poiseuille.values / u0, yy, ":", color="k", label="plane Poiseuille (no RBCs)")
    ax.set_xlabel(r"axial velocity $u/u_0$ [-]")
    ax.set_ylabel("y [µm]")
    ax.set_title("Fig. 10: velocity profiles of plasma and RBC inner fluid", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    _save(fig, out)


def plot_rbc_snapshots(run_ncs, out, t_T0=1.0) -> None:
    """Figs. 4-5: the RBC membranes at t/T0 (nearest record) for each Hct, with the plates."""
    runs = _open_runs(run_ncs)
    fig, axes = plt.subplots(len(runs), 1, figsize=(7, 1.55 * len(runs) + 0.6), squeeze=False)
    for ax, ds in zip(axes[:, 0], runs):
        cfg = json.loads(ds.attrs["config"])
        D = cfg["geometry"]["gap"] * UM
        width = cfg["geometry"]["length"] * UM / 3  # the paper's middle part, L/3
        k = int(np.argmin(np.abs(ds.t_T0.values - t_T0)))
        x, y = ds.rbc_x.values[k] * UM, ds.rbc_y.values[k] * UM
        xc = ds.rbc_xc.values[k] * UM
        channel = ds.attrs.get("scene") == "channel"
        if channel:  # the channel scene: the RBCs in the channel, shown over the middle part
            x0, reps, period = width, (0,), 0.0
        else:
            x0, period = 0.0, ds.attrs["d_rbc"] * ds.attrs["n_rbc"] * UM
            reps = range(-1, int(np.ceil(width / period)) + 1)
        for r in range(x.shape[0]):
            if not np.isfinite(xc[r]):
                continue  # (channel) not in the channel at this record
            dx = xc[r] - x[r].mean()  # draw each RBC at its (wrapped) centroid
            for rep in reps:  # and, periodic, its images tiling the width L/3
                xx = np.append(x[r], x[r][0]) + dx + rep * period
                ax.fill(xx, np.append(y[r], y[r][0]), color="#c33", alpha=0.5, lw=0.8, ec="#800")
        ax.axhline(0, color="k", lw=1.5)
        ax.axhline(D, color="k", lw=1.5)
        ax.set_xlim(x0, x0 + width)
        ax.set_ylim(-0.5, D + 0.5)
        ax.set_aspect("equal")
        ax.set_ylabel("y [µm]", fontsize=8)
        ax.set_title(f"Hct {ds.attrs['hct']:.2f}, t/T0 = {ds.t_T0.values[k]:.2f}, "
                     f"ε_M = {float(ds.eps_M.values[k]):.3f} (flow to the right)", fontsize=8)
        ax.tick_params(labelsize=7)
    label = ("x [µm] (the middle part [L/3, 2L/3] of the channel)" if runs[-1].attrs.get("scene") == "channel"
             else "x [µm] (periodic channel of period d_RBC: the RBC and its images over L/3)")
    axes[-1, 0].set_xlabel(label, fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    fig.suptitle("Figs. 4-5: RBC shapes in the flow", fontsize=9)
    _save(fig, out)


__all__ += ["plot_fahraeus", "plot_eps_vs_hct", "plot_force_vs_hct", "plot_dp_vs_hct", "plot_time_series", "plot_profiles",
            "plot_rbc_snapshots"]


def plot_force_vectors(run_ncs, out, t_T0=None, hcts=(0.10, 0.30, 0.49)) -> None:
    """Fig. 8: fluid force per unit length on the membrane, f l0²/k_l, as arrows.

    At the middle of each run's transit window (channel scene: t/T0 = 1, an RBC in the middle
    part; or at ``t_T0``), for the Hct values in
    ``hcts`` present among the runs (all runs if none is).  Arrows: the total fluid force
    (pressure + viscous) on each membrane particle divided by its local membrane length.
    """
    from . import metrics

    runs = [d for d in _open_runs(run_ncs) if any(abs(d.attrs["hct"] - h) < 1e-6 for h in hcts)] or \
        _open_runs(run_ncs)
    fig, axes = plt.subplots(1, len(runs), figsize=(3.2 * len(runs), 4.2), squeeze=False)
    for ax, ds in zip(axes[0], runs):
        channel = ds.attrs.get("scene") == "channel"
        if t_T0 is None and channel:
            t_show = 1.0
        elif t_T0 is None:
            cfg = json.loads(ds.attrs["config"])
            L = cfg["geometry"]["length"]
            u = ds.rbc_u.mean("rbc").values
            lo, hi = metrics.transit_window(ds.time.values, u, L)
            t_show = 0.5 * (lo + hi) / (L / cfg["fluid"]["inlet_velocity"])
        else:
            t_show = t_T0
        k = int(np.argmin(np.abs(ds.t_T0.values - t_show)))
        # periodic: RBC 0; channel: the first RBC in the middle part at that record
        mid = np.flatnonzero(ds.rbc_in_middle.values[k] > 0)
        i = int(mid[0]) if (channel and mid.size) else 0
        x, y = ds.rbc_x.values[k, i], ds.rbc_y.values[k, i]
        fx = ds.fp_x.values[k, i] + ds.fv_x.values[k, i]
        fy = ds.fp_y.values[k, i] + ds.fv_y.values[k, i]
        ln = metrics.membrane_lengths(x, y)
        scale = ds.attrs["l0"] ** 2 / ds.attrs["k_l"]
        fxn, fyn = scale * fx / ln, scale * fy / ln
        xc = x - x.mean()
        ax.fill(np.append(xc, xc[0]) * UM, np.append(y, y[0]) * UM, color="#f4c7c3", ec="#a33", lw=1)
        q = ax.quiver(xc * UM, y * UM, fxn, fyn, angles="xy", color="k", width=0.006)
        ax.quiverkey(q, 0.62, 0.03, float(np.percentile(np.hypot(fxn, fyn), 90)),
                     f"{np.percentile(np.hypot(fxn, fyn), 90):.1e}", labelpos="E", fontproperties={"size": 7})
        D = json.loads(ds.attrs["config"])["geometry"]["gap"] * UM
        ax.axhline(0, color="k", lw=1.5)
        ax.axhline(D, color="k", lw=1.5)
        ax.set_aspect("equal")
        ax.set_xlim(-0.45 * D, 0.45 * D)
        ax.set_ylim(-0.3, D + 0.3)
        ax.set_title(f"Hct {ds.attrs['hct']:.2f}, t/T0 = {ds.t_T0.values[k]:.2f}", fontsize=8)
        ax.set_xlabel("x - x_c [µm]", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0, 0].set_ylabel("y [µm]", fontsize=8)
    fig.suptitle(r"Fig. 8: fluid force on the membrane, $f\,l_0^2/k_l$ (pressure + viscous; flow to the right)",
                 fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    _save(fig, out)


__all__ += ["plot_force_vectors"]


def plot_calibration(ds: xr.Dataset, out) -> None:
    """Convergence of a calibration: the objective and the ε̄_M ratio per evaluation (by
    stage), and the fitted parameters, from its evaluations dataset."""
    params = json.loads(ds.attrs["parameters"])
    fig, axes = plt.subplots(1 + len(params), 1, figsize=(6.4, 2.4 * (1 + len(params))), sharex=True)
    idx = ds.evaluation.values
    stages = ds.stage.values
    ax = axes[0]
    for i, s in enumerate(dict.fromkeys(stages)):
        sel = stages == s
        ax.plot(idx[sel], ds.objective.values[sel] * 100, "o-", color=f"C{i}", label=f"{s}: max |Δp/Δp0 / Pries - 1|")
        ax.plot(idx[sel], np.abs(ds.eps_ratio.values[sel] - ds.attrs["eps_ratio_target"]) * 100, "s--", ms=3,
                color=f"C{i}", alpha=0.6, label=f"{s}: |ε̄_M ratio - {ds.attrs['eps_ratio_target']:g}|")
    ax.axhline(ds.attrs["eps_ratio_tol"] * 100, color="0.5", lw=0.8, ls=":", label="ε̄_M ratio tolerance")
    ax.set_ylabel("[%]")
    ax.legend(fontsize=7, frameon=False)
    ax.set_title("calibration: every evaluation", fontsize=10)
    for ax, key in zip(axes[1:], params):
        name = key.split(".", 1)[1]
        for i, s in enumerate(dict.fromkeys(stages)):
            sel = stages == s
            ax.semilogy(idx[sel], ds[name].values[sel], "o-", color=f"C{i}", label=s)
        ax.axhline(params[key][0], color="0.5", lw=0.8, ls=":")
        ax.axhline(params[key][1], color="0.5", lw=0.8, ls=":")
        ax.set_ylabel(name)
        ax.legend(fontsize=7, frameon=False)
    axes[-1].set_xlabel("evaluation")
    _save(fig, out)
