"""The seed thesis's validation chapter (its chapter 6) as a report: both schemes side by side.

    sph-jax report --out DIR [--quick] [--sampling sph|strip]

For each Reynolds number of the thesis (0, 0.01, 0.1, 1, 10, 25, 40, 50, 100) the cavity is run
to steady state with ``scheme="thesis"`` (its Liu & Liu 2003 method, 40 x 40) and
``scheme="modern"`` (the default method), and ``DIR/report.md`` gets

1. the vortex-centre table (thesis Tables 1-9): the thesis's row, every reference row, our two
   rows, and the thesis's "% difference" |ref - own| / ref x 100 for each of the three;
2. a centreline figure per Re with reference profiles (thesis Figures 18-23);
3. the absolute-deviation tables at the references' positions (thesis Tables 10-21);
4. a summary table (vortex-centre error, mean / max centreline deviation, particles, steps,
   wall time), with ``report.json`` holding every number.

Every case is run by the cavity job (``sph_jax.jobs.cavity``: Re = 0 as Stokes flow at
Re = 1e-3, 0.1 for the thesis scheme (``jobs.cavity.stokes_re``), the time unit
T = min(L/U, L^2/nu), end time, earliest stop, steady-state test, averaging window and the
modern scheme's per-regime options are its rules), in float64, so that ``sph-jax cavity
--re X --scheme S --x64`` gives the report's numbers. ``--quick`` only shortens the runs.
Notes on the rules that matter for the thesis's cases:

* Sound speed: ``cavity.sound_speed_factor`` (modern: c0 = max(10 U, sqrt(nu U / (dx delta)),
  2 nu / h)) and ``cavity.thesis_sound_speed_factor`` (thesis). At low Re, 2 nu / h is the
  physics, not only free: in a viscous-dominated compressible fluid a density disturbance
  relaxes in nu / c0^2, which must be short against L^2 / nu, i.e. c0 >> nu / L (with
  c0 = 6 nu / L at Re = 0.01, nx = 30, the vortex was 9 % weak).
* Modern scheme below Re = 1: no transport velocity (``jobs.cavity.regime_options``).
* The time step is each scheme's (viscous-limited at low Re: about 9 (L/h)^2 steps per
  diffusion time).
"""

from __future__ import annotations

import json
import os
import time

import numpy as np

from ..analysis.cavity import sample_centreline
from ..analysis.references import SEED_RES, ghia, seed_centrelines, seed_vortex_centres
from ..jobs.base import run_job
from ..jobs.cavity import (
    STOKES_RE,
    THESIS_STOKES_RE,
    CavityJob,
    regime_options,
    run_reynolds,
    run_times,
    steady_window,
)
from .report_write import write_report

__all__ = ["STOKES_RE", "THESIS_STOKES_RE", "REPORT_RES", "QUICK_RES", "SCHEMES",
           "run_settings", "run_case", "percent_difference", "vortex_table", "deviation_table",
           "summary_rows", "report", "reference_check", "load_report", "rewrite_report",
           "local_cubic"]

REPORT_RES = SEED_RES
QUICK_RES = (0.0, 10.0, 100.0)
SCHEMES = ("thesis", "modern")
THESIS_ROW = "thesis (seed, SPH 40x40)"
# (table, point) where the thesis's printed absolute deviation is not |thesis - reference|
# (e.g. Table 13 point 4: |-0.07557 + 0.027| = 0.04857, printed 0.03843); the report
# recomputes every deviation from the printed values
THESIS_DEVIATION_SLIPS = [(13, 4), (16, 8), (16, 11), (16, 15), (16, 16), (16, 17), (16, 18),
                          (18, 4)]


def run_settings(re: float, scheme: str, *, nx: int | None = None, quick: bool = False) -> dict:
    """One case of the report: the cavity job's settings and its rules, in units of T.

    Returns ``{"re", "run_re", "scheme", "nx", "options", "t_unit" (in L/U), "t_end",
    "t_min", "window", "average" (all four in t_unit), "job"}``; ``job``
    holds the ``CavitySettings`` fields that differ from the job's own rules (only the
    lengths of a quick run).
    """
    if scheme not in SCHEMES:
        raise ValueError(f"scheme must be one of {list(SCHEMES)}, got scheme={scheme!r}")
    if not re >= 0:
        raise ValueError(f"re must be >= 0 (0 for Stokes flow), got re={re!r}")
    run_re = run_reynolds(re, scheme)
    if nx is None:
        nx = 12 if quick else (40 if scheme == "thesis" else 50)
    t_end, t_min = run_times(run_re)
    job = {}
    if quick:  # coarse and short: a smoke run of every code path, not a validation
        t_end, t_min = (min(t_end, 2.0), min(t_min, 1.0)) if run_re >= 1 else (0.15, 0.1)
        job = {"t_end": t_end, "t_min": t_min}
    window = steady_window(run_re)
    return {"re": float(re), "run_re": run_re, "scheme": scheme, "nx": int(nx),
            "options": regime_options(run_re, scheme), "t_unit": min(1.0, run_re),
            "t_end": t_end, "t_min": t_min, "window": window,
            "average": min(2 * window, 0.5 * t_end), "job": job}


def run_case(settings: dict, *, sampling: str = "sph", progress: bool = False) -> dict:
    """Run one case of ``run_settings`` with the cavity job (float64) and analyse it.

    Returns the settings plus ``n_particles``, ``c0_factor``, ``dt``, ``n_steps``, ``t_end_run``
    (in t_unit), ``steady``, ``failed``, ``message``, ``wall_s``, ``vortex_centre``,
    ``psi_min``, ``fine`` (u(y), v(x) on 201 points) and ``tables`` (seed table -> values at
    its positions, by ``sampling``).
    """
    t0 = time.perf_counter()
    job = CavityJob(re=settings["re"], nx=settings["nx"], scheme=settings["scheme"],
                    dtype="float64", **settings["job"])
    done = run_job(job, None, progress=progress, log=lambda *_: None)
    summary, res, scene, params = done.summary, done.result, done.prepared.scene, \
        done.prepared.params
    length, lid = float(scene.fluid_hi[0]), float(params.lid_velocity)
    tables, other = {}, {}  # the chosen sampling, and the other one for comparison
    frames = []
    a = {"vortex_centre": [float("nan")] * 2, "psi_min": float("nan"),
         "fine": {"s": [], "u": [], "v": []}}
    if done.analysis is not None:
        a = done.analysis["analysis"]
        frames = job.averaged_frames(res, done.prepared.plan)
        for t in seed_centrelines(settings["re"]):
            for method, dest in ((sampling, tables),
                                 ({"sph": "strip", "strip": "sph"}[sampling], other)):
                val = sample_centreline(res.scene, frames, params, t["position"],
                                        component=t["component"], method=method,
                                        dx=length / settings["nx"], length=length)
                dest[t["table"]] = (np.asarray(val) / lid).tolist()
    return {**settings, "sampling": sampling, "n_particles": scene.n_fluid,
            "n_wall": scene.n_wall + scene.n_moving, "c0_factor": float(params.c0) / lid,
            "dt": float(params.dt), "n_steps": summary["n_steps"],
            "t_end_run": summary["t_end"] / summary["time_unit"],
            "steady": summary["steady"], "failed": done.analysis is None,
            "message": summary["message"], "wall_s": time.perf_counter() - t0,
            "averaged_frames": len(frames),
            "vortex_centre": [float(c) for c in a["vortex_centre"]], "psi_min": a["psi_min"],
            "fine": {k: np.asarray(v).tolist() for k, v in a["fine"].items()},
            "tables": tables, "tables_other_sampling": other}


def percent_difference(ref: float, own: float) -> float:
    """The thesis's "% difference" of a vortex coordinate: |ref - own| / ref x 100."""
    return abs(ref - own) / abs(ref) * 100.0


def vortex_table(re: float, cases: dict) -> dict:
    """Thesis Table 1-9 at ``re`` with our rows. ``cases``: scheme -> run_case result.

    Returns ``{"table", "own": [(label, xc, yc)], "refs": [(source, xc, yc, {label: (%x, %y)})],
    "mean": {label: (mean %x, mean %y)}}``, labels "thesis" (published) and the schemes.
    """
    rows = seed_vortex_centres(re)
    pub = next(r for r in rows if r["source"] == THESIS_ROW)
    own = [("thesis (published)", pub["xc"], pub["yc"])]
    own += [(f"sph_jax {s}", *cases[s]["vortex_centre"]) for s in cases]
    refs = []
    for r in rows:
        if r["source"] == THESIS_ROW:
            continue
        d = {lab: (percent_difference(r["xc"], x), percent_difference(r["yc"], y))
             for lab, x, y in own}
        refs.append((r["source"], r["xc"], r["yc"], d))
    mean = {lab: tuple(float(np.mean([ref[3][lab][k] for ref in refs])) for k in (0, 1))
            for lab, _, _ in own}
    return {"table": pub["table"], "own": own, "refs": refs, "mean": mean}


def deviation_table(table: dict, cases: dict) -> dict:
    """Thesis Table 10-21 with our values: ``table`` from ``seed_centrelines``.

    Returns ``{"table", "component", "reference", "position", "reference_value",
    "values": {label: array}, "deviation": {label: array}, "mean": {label}, "max": {label}}``.
    """
    ref = table["reference_value"]
    values = {"thesis (published)": table["thesis_value"]}
    values.update({f"sph_jax {s}": np.asarray(c["tables"][table["table"]])
                   for s, c in cases.items()})
    dev = {k: np.abs(v - ref) for k, v in values.items()}
    return {"table": table["table"], "component": table["component"], "line": table["line"],
            "reference": table["reference"], "position": table["position"],
            "reference_value": ref, "values": values, "deviation": dev,
            "mean": {k: float(d.mean()) for k, d in dev.items()},
            "max": {k: float(d.max()) for k, d in dev.items()}}


def local_cubic(xs, ys, targets):
    """Interpolate (xs, ys) at ``targets`` by the cubic through the four nearest points."""
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    ok = np.isfinite(ys)
    xs, ys = xs[ok], ys[ok]
    out = []
    for t in np.atleast_1d(targets):
        k = np.argsort(np.abs(xs - t))[:4]
        out.append(np.polyval(np.polyfit(xs[k] - t, ys[k], 3), 0.0))
    return np.array(out)


def reference_check(re: float) -> list[dict]:
    """How far each thesis reference profile at ``re`` is from a more accurate solution.

    Re = 100: Ghia et al. 1982. 0 < Re <= 1: Chantasiriwan's analytic Stokes solution (the
    thesis's Tables 10-11; Stokes flow to 4 digits at these Re). The accurate profile is
    interpolated to the reference's positions by local cubics; returns per table
    ``{"table", "component", "reference", "against", "mean", "max"}`` of the absolute
    difference. A solution on the accurate profile deviates from the reference by about
    this much.
    """
    if float(re) == 100.0:
        g, against = ghia(100), "Ghia et al. 1982"
    elif 0.0 < float(re) <= 1.0:
        g = {t["component"]: (t["position"], t["reference_value"]) for t in seed_centrelines(0.0)}
        against = "Chantasiriwan's analytic Stokes solution"
    else:
        return []
    out = []
    for t in seed_centrelines(re):
        s, val = g[t["component"]]
        d = np.abs(t["reference_value"] - local_cubic(s, val, t["position"]))
        out.append({"table": t["table"], "component": t["component"],
                    "reference": t["reference"], "against": against, "mean": float(d.mean()),
                    "max": float(d.max())})
    return out


def load_report(path: str) -> dict:
    """``report.json`` back into the dict ``report`` returns (float Re keys)."""
    with open(path) as fh:
        rep = json.load(fh)
    for key in ("cases", "vortex", "deviation", "reference_check"):
        rep[key] = {float(k): v for k, v in rep.get(key, {}).items()}
    for per in rep["cases"].values():
        for c in per.values():
            for name in ("tables", "tables_other_sampling"):
                c[name] = {int(k): v for k, v in c.get(name, {}).items()}
    for dts in rep["deviation"].values():
        for d in dts:
            for k in ("position", "reference_value"):
                d[k] = np.asarray(d[k])
            for k in ("values", "deviation"):
                d[k] = {lab: np.asarray(v) for lab, v in d[k].items()}
    return rep


def rewrite_report(out: str) -> dict:
    """Re-render ``out/report.md`` and its figures from ``out/report.json`` (no runs);
    the reference checks are recomputed."""
    rep = load_report(os.path.join(out, "report.json"))
    rep["reference_check"] = {float(re): reference_check(float(re)) for re in rep["res"]}
    rep["deviation_slips"] = THESIS_DEVIATION_SLIPS
    write_report(out, rep)
    return rep


def summary_rows(re: float, cases: dict, vt: dict, dts: list) -> list[dict]:
    """Summary rows at ``re``: the published thesis and each scheme."""
    rows = []
    for lab in ["thesis (published)"] + [f"sph_jax {s}" for s in cases]:
        c = cases.get(lab.removeprefix("sph_jax "))
        dev = [d["deviation"][lab] for d in dts]
        rows.append({
            "re": re, "label": lab,
            "vortex_centre": next([x, y] for k, x, y in vt["own"] if k == lab),
            "vortex_pct_x": vt["mean"][lab][0], "vortex_pct_y": vt["mean"][lab][1],
            "dev_mean": float(np.mean(np.concatenate(dev))) if dev else None,
            "dev_max": float(np.max(np.concatenate(dev))) if dev else None,
            "dev_mean_tables": {d["table"]: d["mean"][lab] for d in dts},
            "particles": c["n_particles"] if c else 1600, "steps": c["n_steps"] if c else None,
            "wall_s": c["wall_s"] if c else None, "message": c["message"] if c else "",
            "failed": c["failed"] if c else False})
    return rows


def report(out: str, *, res=None, schemes=SCHEMES, quick: bool = False, sampling: str = "sph",
           nx: dict | None = None, progress: bool = False) -> dict:
    """Run every case and write ``out/report.md``, ``out/report.json`` and the figures.

    ``res`` defaults to the thesis's nine (``QUICK_RES`` with ``quick``); ``nx``: scheme ->
    particles per side (default 40 thesis, 50 modern; 12 with ``quick``). Returns the report
    dict (``cases``, ``vortex``, ``deviation``, ``summary``, ``wall_s``).
    """
    if sampling not in ("sph", "strip"):
        raise ValueError(f"sampling must be 'sph' or 'strip', got sampling={sampling!r}")
    res = tuple(QUICK_RES if quick else REPORT_RES) if res is None else tuple(res)
    for re in res:
        if float(re) not in SEED_RES:
            raise ValueError(f"re={re!r} has no thesis table; valid values are {list(SEED_RES)}")
    nx = nx or {}
    os.makedirs(out, exist_ok=True)
    t0 = time.perf_counter()
    cases, vortex, deviation, summary = {}, {}, {}, []
    for re in res:
        per = {}
        for s in schemes:
            st = run_settings(float(re), s, nx=nx.get(s), quick=quick)
            c = run_case(st, sampling=sampling, progress=progress)
            print(f"Re = {re:g} {s:>6}: nx {c['nx']}, {c['n_steps']} steps, {c['wall_s']:.0f} s, "
                  f"centre ({c['vortex_centre'][0]:.4f}, {c['vortex_centre'][1]:.4f}); "
                  f"{c['message']}", flush=True)
            per[s] = c
        cases[float(re)] = per
        vortex[float(re)] = vortex_table(float(re), per)
        deviation[float(re)] = [deviation_table(t, per) for t in seed_centrelines(float(re))]
        summary += summary_rows(float(re), per, vortex[float(re)], deviation[float(re)])
    rep = {"res": list(res), "schemes": list(schemes), "quick": quick, "sampling": sampling,
           "cases": cases, "vortex": vortex, "deviation": deviation, "summary": summary,
           "reference_check": {float(re): reference_check(float(re)) for re in res},
           "deviation_slips": THESIS_DEVIATION_SLIPS,
           "wall_s": time.perf_counter() - t0}
    write_report(out, rep)
    with open(os.path.join(out, "report.json"), "w") as fh:
        json.dump(rep, fh, indent=1, default=_jsonable)
    return rep


def _jsonable(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(type(o))
