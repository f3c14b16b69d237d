"""The validation target's two tables (``snakemake --cores 2 validate``): do the scenes agree,
and is the production scheme converged?

- :func:`scenes_dataset`: the periodic box against the channel at every sweep hematocrit
  (both at the requested discharge hematocrit H_D; each scene's measured H_D is carried),
  the relative difference periodic / channel - 1 of every metric, and whether Δp/Δp0 and
  ε̄_M meet :data:`SCENE_CRITERIA`.
- :func:`convergence_dataset`: each numerical variant of the production scene against the
  production run at the same hematocrit: the absolute change of Δp/Δp0 and the relative
  change of ε̄_M, and whether they meet :data:`CONVERGENCE_CRITERIA`.

Each is written as netCDF, Markdown and one figure (:func:`write_scenes`,
:func:`write_convergence`).  The criteria are the project's targets (docs/validation.md).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import xarray as xr

from ..errors import UserError
from ..physics.pries import relative_viscosity

__all__ = ["SCENE_CRITERIA", "CONVERGENCE_CRITERIA", "scenes_dataset", "convergence_dataset", "write_scenes",
           "write_convergence"]

#: largest |periodic / channel - 1| at which the scenes agree, per metric
SCENE_CRITERIA = {"dp_ratio": 0.03, "eps_M_mean": 0.05}
#: largest change of a variant against production: Δp/Δp0 absolute, ε̄_M relative
CONVERGENCE_CRITERIA = {"dp_ratio": 0.02, "eps_M_mean": 0.05}
#: metrics of the scene comparison (sweep variables, each with a ``_sem``)
SCENE_METRICS = ("dp_ratio", "eps_M_mean", "hct_discharge", "hct_tube", "F_pressure", "F_viscous", "F_total")


def _common_hct(a: xr.Dataset, b: xr.Dataset, what: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ha, hb = np.round(a.hct.values, 6), np.round(b.hct.values, 6)
    common = np.intersect1d(ha, hb)
    if not common.size:
        raise UserError(f"{what}: no common Hct ({ha.tolist()} vs {hb.tolist()})")
    ia = np.array([int(np.flatnonzero(ha == h)[0]) for h in common])
    ib = np.array([int(np.flatnonzero(hb == h)[0]) for h in common])
    return common, ia, ib


def scenes_dataset(periodic: xr.Dataset, channel: xr.Dataset) -> xr.Dataset:
    """The scene comparison (module docstring) of two sweep datasets at their common Hct."""
    hct, ip, ic = _common_hct(periodic, channel, "scene comparison")
    data = {}
    for m in SCENE_METRICS:
        a, b = periodic[m].values[ip], channel[m].values[ic]
        sa, sb = periodic[m + "_sem"].values[ip], channel[m + "_sem"].values[ic]
        units = periodic[m].attrs.get("units", "1")
        data[f"{m}_periodic"] = ("hct", a, dict(units=units, long_name=f"{m}, periodic scene"))
        data[f"{m}_channel"] = ("hct", b, dict(units=units, long_name=f"{m}, channel scene"))
        data[f"{m}_periodic_sem"] = ("hct", sa, dict(units=units, long_name=f"standard error of {m}, periodic"))
        data[f"{m}_channel_sem"] = ("hct", sb, dict(units=units, long_name=f"standard error of {m}, channel"))
        data[f"{m}_rel_diff"] = ("hct", a / b - 1.0, dict(units="1", long_name=f"{m}: periodic / channel - 1"))
        data[f"{m}_rel_diff_sem"] = ("hct", np.hypot(sa / b, a * sb / b**2),
                                     dict(units="1", long_name=f"standard error of {m}_rel_diff"))
    for m, tol in SCENE_CRITERIA.items():
        data[f"{m}_agrees"] = ("hct", (np.abs(data[f"{m}_rel_diff"][1]) <= tol).astype(np.int8),
                               dict(units="1", long_name=f"1 if |{m} periodic / channel - 1| <= {tol:g}"))
    gap = float(json.loads(periodic.attrs["run_config"])["geometry"]["gap"])
    data["pries1992_channel"] = ("hct", np.asarray(relative_viscosity(gap * 1e6, data["hct_discharge_channel"][1]), float),
                                 dict(units="1", long_name="Pries et al. 1992 at the channel's measured H_D"))
    ds = xr.Dataset(data, coords=dict(hct=("hct", hct, dict(units="1", long_name="requested discharge "
                                                                                   "hematocrit H_D"))))
    ds.attrs = dict(title="hctsweep validation: periodic box against channel at the same H_D",
                    criteria=", ".join(f"|{m} periodic/channel - 1| <= {t:g}" for m, t in SCENE_CRITERIA.items()),
                    periodic_config=periodic.attrs.get("run_config", ""),
                    channel_config=channel.attrs.get("run_config", ""), gap=gap)
    return ds


def _members(sweeps) -> list:
    return list(sweeps) if isinstance(sweeps, (list, tuple)) else [sweeps]


def _ensemble_at(members: list, hct: np.ndarray) -> dict:
    """Per Hct, the mean over ``members`` (sweeps of one variant, e.g. its placements) of
    Δp/Δp0, ε̄_M and H_D, and the standard error of each mean: the members' standard
    deviation / sqrt(K) for K >= 2 members (it includes everything that differs between
    them, time-block noise too), the block standard error of the single member for K = 1."""
    at = [m.isel(hct=[int(np.flatnonzero(np.round(m.hct.values, 6) == h)[0]) for h in hct]) for m in members]
    n = len(members)
    out = {"members": n}
    for k in ("dp_ratio", "eps_M_mean", "hct_discharge"):
        v = np.array([m[k].values for m in at])
        out[k] = v.mean(axis=0)
        if n >= 2:
            out[k + "_sem"] = v.std(axis=0, ddof=1) / np.sqrt(n)
        else:
            out[k + "_sem"] = at[0][k + "_sem"].values if k + "_sem" in at[0] else np.full(hct.size, np.nan)
    return out


def convergence_dataset(sweeps: dict, reference: str) -> xr.Dataset:
    """``sweeps``: variant name -> its sweep dataset, or a list of them (an ensemble, e.g.
    one per placement of the RBCs on the lattice, ``geometry.rbc_offset``: each variant is
    then the mean of its members); one of the names is ``reference``, the production scheme.
    Every variant against it at the common Hct (module docstring)."""
    if reference not in sweeps:
        raise UserError(f"convergence: reference variant {reference!r} is not among {', '.join(sweeps)}")
    ref_members = _members(sweeps[reference])
    variants = [v for v in sweeps if v != reference]
    if not variants:
        raise UserError("convergence: no variant besides the reference")
    hct = None
    for v in [reference] + variants:
        for m in _members(sweeps[v]):
            h, _, _ = _common_hct(m, ref_members[0], f"convergence ({v})")
            hct = h if hct is None else np.intersect1d(hct, h)
    if not hct.size:
        raise UserError("convergence: the variants share no Hct")
    shape = (len(variants), hct.size)
    out = {k: np.full(shape, np.nan) for k in ("dp_ratio", "dp_ratio_change", "dp_ratio_change_sem", "eps_M_mean",
                                               "eps_M_change", "eps_M_change_sem", "hct_discharge",
                                               "hct_discharge_change")}
    ref = _ensemble_at(ref_members, hct)
    d_ref, e_ref, sd_ref, se_ref = ref["dp_ratio"], ref["eps_M_mean"], ref["dp_ratio_sem"], ref["eps_M_mean_sem"]
    members = np.zeros(len(variants), np.int64)
    for i, v in enumerate(variants):
        ens = _ensemble_at(_members(sweeps[v]), hct)
        members[i] = ens["members"]
        d, e = ens["dp_ratio"], ens["eps_M_mean"]
        out["dp_ratio"][i], out["eps_M_mean"][i], out["hct_discharge"][i] = d, e, ens["hct_discharge"]
        out["hct_discharge_change"][i] = ens["hct_discharge"] - ref["hct_discharge"]
        out["dp_ratio_change"][i] = d - d_ref
        out["dp_ratio_change_sem"][i] = np.hypot(ens["dp_ratio_sem"], sd_ref)
        out["eps_M_change"][i] = e / e_ref - 1.0
        out["eps_M_change_sem"][i] = np.hypot(ens["eps_M_mean_sem"] / e_ref, e * se_ref / e_ref**2)
    meta = dict(dp_ratio=("1", "Δp/Δp0 of the variant (mean over its members)"),
                dp_ratio_change=("1", "Δp/Δp0(variant) - Δp/Δp0(production)"),
                dp_ratio_change_sem=("1", "standard error of dp_ratio_change"),
                eps_M_mean=("1", "mean deformation index of the variant (mean over its members)"),
                eps_M_change=("1", "eps_M(variant) / eps_M(production) - 1"),
                eps_M_change_sem=("1", "standard error of eps_M_change"),
                hct_discharge=("1", "measured discharge hematocrit of the variant (mean over its members)"),
                hct_discharge_change=("1", "H_D(variant) - H_D(production)"))
    data = {k: (("variant", "hct"), v, dict(units=meta[k][0], long_name=meta[k][1])) for k, v in out.items()}
    tol_d, tol_e = CONVERGENCE_CRITERIA["dp_ratio"], CONVERGENCE_CRITERIA["eps_M_mean"]
    data["converged"] = (("variant", "hct"),
                         ((np.abs(out["dp_ratio_change"]) <= tol_d) & (np.abs(out["eps_M_change"]) <= tol_e))
                         .astype(np.int8),
                         dict(units="1", long_name=f"1 if |dp_ratio_change| <= {tol_d:g} and |eps_M_change| <= "
                                                   f"{tol_e:g}"))
    data["members"] = ("variant", members, dict(units="1", long_name="runs averaged per variant and Hct"))
    data["dp_ratio_production"] = ("hct", d_ref, dict(units="1", long_name="Δp/Δp0 of the production scheme"))
    data["dp_ratio_production_sem"] = ("hct", sd_ref, dict(units="1", long_name="its standard error"))
    data["eps_M_production"] = ("hct", e_ref, dict(units="1", long_name="eps_M of the production scheme"))
    data["eps_M_production_sem"] = ("hct", se_ref, dict(units="1", long_name="its standard error"))
    ds = xr.Dataset(data, coords=dict(
        variant=("variant", np.array(variants, dtype=object), dict(units="1", long_name="numerical variant")),
        hct=("hct", hct, dict(units="1", long_name="requested discharge hematocrit H_D"))))
    ds.attrs = dict(title="hctsweep validation: convergence of the production scheme", reference=reference,
                    reference_members=int(ref["members"]),
                    criteria=f"|Δ(Δp/Δp0)| <= {tol_d:g}, |Δε̄_M/ε̄_M| <= {tol_e:g}")
    return ds


def _write_nc(ds: xr.Dataset, path: Path) -> None:
    from ..io.netcdf import write_netcdf

    write_netcdf(ds, path)


def _write_text(text: str, path: Path) -> None:
    from ..io.netcdf import atomic_path

    with atomic_path(path) as tmp:
        Path(tmp).write_text(text, encoding="utf-8")


def scenes_markdown(ds: xr.Dataset) -> str:
    """The scene comparison as a Markdown table."""
    lines = ["| H_D | H_D periodic / channel | H_T periodic / channel | Δp/Δp0 periodic | Δp/Δp0 channel | Δ | "
             "ε̄_M periodic | ε̄_M channel | Δ | agree |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|:---:|"]
    for i, h in enumerate(ds.hct.values):
        def v(name):
            return float(ds[name].values[i])
        ok = bool(ds.dp_ratio_agrees.values[i]) and bool(ds.eps_M_mean_agrees.values[i])
        lines.append(
            f"| {h:.2f} | {v('hct_discharge_periodic'):.4f} / {v('hct_discharge_channel'):.4f} | "
            f"{v('hct_tube_periodic'):.4f} / {v('hct_tube_channel'):.4f} | "
            f"{v('dp_ratio_periodic'):.3f} ± {v('dp_ratio_periodic_sem'):.3f} | "
            f"{v('dp_ratio_channel'):.3f} ± {v('dp_ratio_channel_sem'):.3f} | "
            f"{v('dp_ratio_rel_diff') * 100:+.1f} % | "
            f"{v('eps_M_mean_periodic'):.4f} | {v('eps_M_mean_channel'):.4f} | {v('eps_M_mean_rel_diff') * 100:+.1f} % "
            f"| {'yes' if ok else 'no'} |")
    crit = ", ".join(f"{m} within {t * 100:g} %" for m, t in SCENE_CRITERIA.items())
    return ("Periodic box against channel at the same requested H_D; Δ = periodic / channel - 1; "
            f"agree: {crit}.\n\n" + "\n".join(lines) + "\n")


def convergence_markdown(ds: xr.Dataset) -> str:
    """The convergence table as Markdown: per variant and Hct, Δ(Δp/Δp0) and Δε̄_M/ε̄_M,
    each ± its standard error."""
    hs = [f"{h:.2f}" for h in ds.hct.values]
    head = "| variant | " + " | ".join(f"Δ(Δp/Δp0) @ {h}" for h in hs) + " | " + \
        " | ".join(f"Δε̄_M @ {h}" for h in hs) + " | converged |"
    lines = [head, "|---|" + "---:|" * (2 * len(hs)) + ":---:|"]
    prod = " | ".join(f"{d:.3f} ± {e:.3f}" for d, e in zip(ds.dp_ratio_production.values,
                                                          ds.dp_ratio_production_sem.values))
    prod_e = " | ".join(f"{e:.4f}" for e in ds.eps_M_production.values)
    lines.append(f"| production (value) | {prod} | {prod_e} | |")
    for i, v in enumerate(ds.variant.values):
        d = " | ".join(f"{x:+.3f} ± {u:.3f}" for x, u in zip(ds.dp_ratio_change.values[i],
                                                            ds.dp_ratio_change_sem.values[i]))
        e = " | ".join(f"{x * 100:+.1f} ± {u * 100:.1f} %" for x, u in zip(ds.eps_M_change.values[i],
                                                                          ds.eps_M_change_sem.values[i]))
        n_ok = int(ds.converged.values[i].sum())
        lines.append(f"| {v} | {d} | {e} | {n_ok}/{len(hs)} |")
    k = sorted({int(ds.attrs.get("reference_members", 1)), *(int(m) for m in ds.members.values)})
    runs = (f"each value the mean of {'/'.join(map(str, k))} runs per variant and Hct, ± the standard error of "
            "that mean from their spread" if k != [1] else "one run per variant and Hct, ± block standard errors")
    return (f"Each variant against the production scheme ({ds.attrs['reference']}) at the same requested H_D "
            f"({runs}); converged: {ds.attrs['criteria']}.\n\n" + "\n".join(lines) + "\n")


def _write_tables(ds: xr.Dataset, directory, stem: str, text: str):
    """STEM.nc and STEM.md in ``directory``; returns (the PNG's path, matplotlib.pyplot)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    _write_nc(ds, d / f"{stem}.nc")
    _write_text(text, d / f"{stem}.md")
    return d / f"{stem}.png", plt


def write_scenes(ds: xr.Dataset, directory) -> str:
    """scenes.nc, scenes.md and scenes.png in ``directory``; returns the Markdown."""
    text = scenes_markdown(ds)
    png, plt = _write_tables(ds, directory, "scenes", text)
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    for scene, mk in (("periodic", "o"), ("channel", "s")):
        hd = ds[f"hct_discharge_{scene}"].values
        ax[0].errorbar(hd, ds[f"dp_ratio_{scene}"].values, ds[f"dp_ratio_{scene}_sem"].values, marker=mk, ls="-",
                       capsize=2, label=scene)
        ax[1].errorbar(hd, ds[f"eps_M_mean_{scene}"].values, ds[f"eps_M_mean_{scene}_sem"].values, marker=mk,
                       ls="-", capsize=2, label=scene)
    h = np.linspace(0.0, max(0.5, float(ds.hct_discharge_channel.max())), 101)
    ax[0].plot(h, relative_viscosity(ds.attrs["gap"] * 1e6, h), "k--", lw=1, label="Pries et al. 1992")
    ax[0].set(xlabel="measured discharge hematocrit H_D", ylabel="Δp/Δp0")
    ax[1].set(xlabel="measured discharge hematocrit H_D", ylabel="ε̄_M")
    for a in ax:
        a.legend(fontsize=8)
        a.grid(alpha=0.3)
    fig.suptitle("periodic box against channel", fontsize=10)
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)
    return text


def write_convergence(ds: xr.Dataset, directory) -> str:
    """convergence.nc, convergence.md and convergence.png in ``directory``; returns the Markdown."""
    text = convergence_markdown(ds)
    png, plt = _write_tables(ds, directory, "convergence", text)
    nv, nh = ds.sizes["variant"], ds.sizes["hct"]
    fig, ax = plt.subplots(1, 2, figsize=(10, 0.35 * nv + 1.8), sharey=True)
    y = np.arange(nv)
    w = 0.8 / nh
    for j, h in enumerate(ds.hct.values):
        off = (j - (nh - 1) / 2) * w
        ax[0].barh(y + off, ds.dp_ratio_change.values[:, j], w, xerr=ds.dp_ratio_change_sem.values[:, j],
                   label=f"H_D {h:.2f}")
        ax[1].barh(y + off, 100 * ds.eps_M_change.values[:, j], w, xerr=100 * ds.eps_M_change_sem.values[:, j])
    for a, tol in ((ax[0], CONVERGENCE_CRITERIA["dp_ratio"]), (ax[1], 100 * CONVERGENCE_CRITERIA["eps_M_mean"])):
        a.axvspan(-tol, tol, color="0.9", zorder=0)
        a.axvline(0.0, color="k", lw=0.8)
        a.grid(axis="x", alpha=0.3)
    ax[0].set(yticks=y, yticklabels=list(ds.variant.values), xlabel="Δ(Δp/Δp0) against production")
    ax[1].set(xlabel="Δε̄_M / ε̄_M against production (%)")
    ax[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)
    return text
