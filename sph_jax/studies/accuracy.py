"""Accuracy against the converged solution: the error budget and the convergence study.

Every error here is against ``analysis.converged`` (finite differences, Richardson-
extrapolated; ``references.converged``) at Ghia's stations, with Ghia's kept beside.

* ``budget(out)``: the cavity at Re = 100, nx = 50, the main job's rules, changing one
  ingredient at a time from the default (``BUDGET``), plus the post-processing's own
  error (``sampling_error``: the converged field put on the particles and analysed as a
  run is). Writes ``budget.json`` and ``budget.md``.
* ``wall_consistency(re, nx)``: the viscous term at each wall, a priori (the converged field
  on the particles, the SPH viscous acceleration against nu lap v).
* ``convergence(out)``: errors, observed order in dx and wall time over resolutions and Re
  for each method configuration (``CONFIGS``); ``convergence.json``, ``convergence.md`` and
  ``error_vs_time.png`` (one line per configuration).

Each run is a fresh process (``python -m sph_jax.studies.accuracy --one``), so that its
wall time includes its compilation and no run sees another's caches.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import subprocess
import sys
import time

import numpy as np

__all__ = ["BUDGET", "CONFIGS", "CASES", "budget", "convergence", "sampling_error",
           "wall_consistency", "wall_consistency_table", "viscous_acceleration",
           "distance_to_walls", "run_one",
           "ERROR_KEYS", "effective_reynolds", "effective_reynolds_of_run",
           "re_range"]

ERROR_KEYS = ("converged_u_rms", "converged_v_rms", "converged_u_max", "converged_v_max",
              "converged_vortex_distance", "converged_psi_min_rel", "ghia_u_rms", "ghia_v_rms")

# One change at a time from the defaults (settings of jobs.cavity.CavitySettings).
BUDGET = {
    "default": ("the main job (Wendland C4, h = 2 dx, quadratic wall velocity, c0 = 10 U)", {}),
    "walls: linear velocity": ("the linear wall velocity (the quadratic's fit without the "
                               "curvature)", {"options": {"wall_velocity": "linear"}}),
    "walls: Adami velocity": ("Adami 2012's mirrored wall velocity 2 v_w - <v_f>",
                              {"options": {"wall_velocity": "adami"}}),
    "walls: per-pair mirror": ("Morris 1997's per-pair mirror",
                               {"options": {"wall_velocity": "mirror"}}),
    "kernel: quintic, h = 1.2 dx": ("the quintic spline at h = 1.2 dx (support 3.6 dx)",
                                    {"options": {"kernel": "quintic", "h_factor": 1.2}}),
    "kernel: h = 2.4 dx": ("Wendland C4 at h = 2.4 dx (support 4.8 dx)",
                           {"options": {"h_factor": 2.4}}),
    "Mach: c0 = 20 U": ("half the Mach number (and dt), p_b = rho0 c0^2 four times larger",
                        {"options": {"c0_factor": 20.0}}),
    "Mach: c0 = 20 U, same p_b": ("half the Mach number, the background pressure kept",
                                  {"options": {"c0_factor": 20.0, "pb_factor": 0.25}}),
    "disorder: p_b / 2": ("half the transport velocity's background pressure",
                          {"options": {"pb_factor": 0.5}}),
    "disorder: no transport velocity": ("plain WCSPH, no background-pressure shifting",
                                        {"options": {"transport_velocity": False}}),
    "transport: Adami's stress": ("Adami's div(rho v (v~ - v)) / rho in place of the drift's "
                                  "ALE term ((v~ - v) . grad) v (the default until 2026-12-24)",
                                  {"options": {"transport_stress": "conservative"}}),
    "transport: no stress": ("the drift without a momentum term",
                             {"options": {"transport_stress": "none"}}),
    "viscosity: eta = 0.1 dx": ("Morris's regulariser eta = 0.1 dx (eta^2 = 0.0025 h^2) in "
                                "place of his 0.1 h: the interior Laplacian 0.995 instead of "
                                "0.98", {"options": {"viscous_regulariser": 0.0025}}),
    "walls: depth floor dx / 4": ("the fluid's depth in front of a wall floored at a quarter "
                                  "spacing (Scene.wall_depth_floor; the default until "
                                  "2026-12-24) instead of half",
                                  {"options": {"wall_depth_floor": 0.25}}),
    "disorder: p_b x 2": ("twice the background pressure (stable at the lid's corner with "
                          "the default depth floor, dx / 2)", {"options": {"pb_factor": 2.0}}),
    "averaging: 1 L/U": ("results from the last 1 L/U instead of 2 W = 20 L/U",
                         {"average_time": 1.0}),
}

# Method configurations of the convergence study: today's default and the ones before it
# (each with the drift term and wall-depth floor it had then: Adami's stress, dx / 4).
_THEN = {"transport_stress": "conservative", "wall_depth_floor": 0.25}
CONFIGS = {"default": {},
           "quintic, h = 1.2 dx, linear walls (default until 2026-12-22)":
               {"options": {"kernel": "quintic", "h_factor": 1.2, "wall_velocity": "linear",
                            **_THEN}},
           "before (Adami walls, quintic, h = dx)":
               {"options": {"kernel": "quintic", "wall_velocity": "adami", "h_factor": 1.0,
                            **_THEN}}}
CASES = ((100.0, 25), (100.0, 50), (100.0, 100), (400.0, 50), (400.0, 100), (1000.0, 50),
         (1000.0, 100))


def run_one(settings: dict, out: str) -> dict:
    """One cavity job (in this process): its errors, status and times."""
    from ..jobs import cavity

    t0 = time.perf_counter()
    s = cavity.run(out, force=True, progress=False, **settings)
    row = {"status": s["status"], "re": s["re"], "nx": s["nx"], "n_steps": s.get("n_steps"),
           "t_end": s.get("t_end"), "wall_s": time.perf_counter() - t0,
           "run_s": s.get("run_s"), "compile_s": s.get("compile_s")}
    if "errors" in s:
        e = s["errors"]
        row.update({k: e.get(k) for k in ERROR_KEYS}, vortex_centre=s["vortex_centre"],
                   psi_min=s["psi_min"])
    return row


def _spawn(settings: dict, out: pathlib.Path) -> dict:
    cmd = [sys.executable, "-m", "sph_jax.studies.accuracy", "--one", json.dumps(settings),
           str(out)]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        return {"status": "failed", "message": p.stderr[-1500:], **settings}
    return json.loads(p.stdout.strip().splitlines()[-1])


def _converged_on_particles(re, nx, n_fd, solution, options):
    """``cavity.setup(re, nx, **options)`` with the fluid's velocity (and transport velocity)
    taken from the converged solution ``(psi, omega)`` (``solution``, or solved on an ``n_fd``
    grid), u = psi_y, v = -psi_x of its quintic spline. Returns ``(scene, state, params,
    (psi, omega))``."""
    import equinox as eqx
    import scipy.interpolate as si

    from ..analysis import converged as fd
    from ..cases import cavity

    psi, omega = solution or fd.solve_cavity(n_fd, fd.continuation((re,)))[float(re)]
    g = np.linspace(0.0, 1.0, psi.shape[0])
    field = si.RectBivariateSpline(g, g, psi, kx=5, ky=5, s=0)
    scene, state, params = cavity.setup(re=re, nx=nx, **options)
    x = np.asarray(state.x[:scene.n_fluid])
    v = np.stack([field.ev(x[:, 0], x[:, 1], dy=1), -field.ev(x[:, 0], x[:, 1], dx=1)], 1)
    vj = state.v.at[:scene.n_fluid].set(np.asarray(v, np.asarray(state.v).dtype))
    return scene, eqx.tree_at(lambda s: (s.v, s.vt), state, (vj, vj)), params, (psi, omega)


def sampling_error(re: float = 100.0, nx: int = 50, *, n_fd: int = 128, order: int = 2,
                   **options) -> dict:
    """The post-processing's own error: the finite-difference solution on an ``n_fd`` grid,
    its velocity put on the particles of the cavity set-up (``options``: its Scene options)
    and analysed as a run is (``analysis.cavity.analyse_cavity``), against that same field's
    exact centrelines and vortex. Returns RMS / max errors, vortex distance and the psi_min
    bias."""
    from ..analysis import converged as fd
    from ..analysis.cavity import analyse_cavity, centrelines
    from ..analysis.references import GHIA_STATIONS_U, GHIA_STATIONS_V

    scene, state, params, (psi, _) = _converged_on_particles(re, nx, n_fd, None, options)
    ys, xs = np.asarray(GHIA_STATIONS_U), np.asarray(GHIA_STATIONS_V)
    u_s, v_s = centrelines(scene, [state], params, ys, xs, order=order)
    du, dv = u_s - fd.centreline_u(psi, ys), v_s - fd.centreline_v(psi, xs)
    a = analyse_cavity(scene, [state], params, re=re, order=order)
    xc, yc, pm = fd.primary_vortex(psi)
    return {"u_rms": float(np.sqrt(np.mean(du**2))), "u_max": float(np.abs(du).max()),
            "v_rms": float(np.sqrt(np.mean(dv**2))), "v_max": float(np.abs(dv).max()),
            "vortex_distance": float(np.hypot(a["vortex_centre"][0] - xc,
                                              a["vortex_centre"][1] - yc)),
            "psi_min_rel": float((a["psi_min"] - pm) / abs(pm))}


def viscous_acceleration(scene, state, params) -> np.ndarray:
    """The fluid's viscous acceleration alone, ``(n_fluid, dim)`` float64: ``evaluate_rates``
    with nu minus with nu = 0, so that pressure, transport and repulsion cancel (a fresh list
    for ``state.x``)."""
    import equinox as eqx

    from ..engine import neighbours as nbl
    from ..engine.rates import evaluate_rates

    nf = scene.n_fluid
    nl = nbl.build(scene, state.x)
    acc = [np.asarray(evaluate_rates(scene, state, nl, p, state.rho[:nf]).dvdt[:nf], np.float64)
           for p in (params, eqx.tree_at(lambda p: p.nu, params, params.nu * 0))]
    return acc[0] - acc[1]


def distance_to_walls(x, length: float = 1.0) -> np.ndarray:
    """Distance ``(M,)`` of points ``x`` ``(M, 2)`` to the nearest wall of the square cavity."""
    x = np.asarray(x)
    return np.min(np.stack([x[:, 0], length - x[:, 0], x[:, 1], length - x[:, 1]]), axis=0)


def wall_consistency(re: float = 100.0, nx: int = 50, *, n_fd: int = 128, edge: float = 0.1,
                     solution=None, **options) -> dict:
    """The viscous term's consistency at the walls, a priori: the finite-difference solution
    on an ``n_fd`` grid put on the particles of the cavity set-up (as ``sampling_error``), its
    SPH viscous acceleration (``evaluate_rates`` with nu minus with nu = 0, so that pressure,
    transport and repulsion cancel) against nu lap v from the same solution's vorticity
    (lap u = -omega_y, lap v = omega_x).

    Summed (times dx^dim) over the fluid within one kernel support of each face, the face's
    tangential component: ``faces[name]["middle"]`` for the stretch ``edge`` from its ends,
    ``"ends"`` for the two corner stretches; each ``{"sph", "exact"}``. Along the middle the
    two agree when the wall velocity continues the profile consistently; at the lid's
    corners the stress is singular (its integral grows like log n_fd), so the ends have no
    converged value and show only where a deficit sits. ``interior``: relative RMS and the
    least-squares slope sph / exact beyond one support from every wall. ``solution``:
    ``(psi, omega)`` of ``analysis.converged.solve_cavity`` at ``re`` (default: solved here
    on ``n_fd``).
    """
    import scipy.interpolate as si

    from ..physics.kernels import get_kernel

    scene, st, params, (psi, omega) = _converged_on_particles(re, nx, n_fd, solution, options)
    g = np.linspace(0.0, 1.0, psi.shape[0])
    f_om = si.RectBivariateSpline(g, g, omega, kx=5, ky=5, s=0)
    nf, dx = scene.n_fluid, 1.0 / nx
    x = np.asarray(st.x[:nf], np.float64)
    lap = np.stack([-f_om.ev(x[:, 0], x[:, 1], dy=1), f_om.ev(x[:, 0], x[:, 1], dx=1)], 1)
    sph, exact = viscous_acceleration(scene, st, params), float(params.nu) * lap
    reach = get_kernel(scene.kernel).support * float(params.h)
    faces = {"lid": (1 - x[:, 1], x[:, 0], 0), "bottom": (x[:, 1], x[:, 0], 0),
             "left": (x[:, 0], x[:, 1], 1), "right": (1 - x[:, 0], x[:, 1], 1)}
    out = {"re": re, "nx": nx, "n_fd": psi.shape[0] - 1, "faces": {}}
    for name, (depth, along, comp) in faces.items():
        band = depth < reach
        mid = band & (along >= edge) & (along <= 1 - edge)
        out["faces"][name] = {
            part: {"sph": float(sph[m, comp].sum() * dx**2), "exact": float(exact[m, comp].sum()
                                                                            * dx**2)}
            for part, m in (("middle", mid), ("ends", band & ~mid))}
    deep = distance_to_walls(x) > reach
    e, a = exact[deep], sph[deep]
    out["interior"] = {"rel_rms": float(np.sqrt(np.mean((a - e) ** 2) / np.mean(e**2))),
                       "slope": float(np.sum(a * e) / np.sum(e * e))}
    return out


def wall_consistency_table(cases, wall_velocities=("linear", "quadratic"), *,
                           n_fd: int = 256) -> str:
    """``wall_consistency`` for each (re, nx) of ``cases`` and each ``Scene.wall_velocity``, as
    a markdown table of sph / exact - 1 per face, middle and ends."""
    from ..analysis import converged as fd

    faces = ("lid", "bottom", "left", "right")
    lines = ["| Re | nx | wall velocity | " + " | ".join(f"{f} middle" for f in faces) + " | "
             + " | ".join(f"{f} ends" for f in faces) + " | interior slope |",
             "|" + "---|" * 12]
    res = sorted({float(re) for re, _ in cases})
    solutions = fd.solve_cavity(n_fd, fd.continuation(res))
    for re, nx in cases:
        for wv in wall_velocities:
            r = wall_consistency(re, nx, solution=solutions[float(re)], wall_velocity=wv)
            rel = [r["faces"][f][p]["sph"] / r["faces"][f][p]["exact"] - 1
                   for p in ("middle", "ends") for f in faces]
            lines.append(f"| {re:g} | {nx} | {wv} | " + " | ".join(f"{100 * e:+.1f} %" for e in rel)
                         + f" | {r['interior']['slope']:.3f} |")
    return "\n".join(lines) + "\n"


def effective_reynolds(s, u, v, res, *, n_fd: int = 128) -> dict:
    """The Reynolds number whose steady cavity the centrelines fit best: a measure of a
    run's numerical dissipation.

    ``u`` (on x = L/2, at heights ``s``) and ``v`` (on y = L/2, at ``s`` along x), in units
    of L and U, are compared with the finite-difference solution on an ``n_fd``-cell grid
    (``analysis.converged.solve_cavity``) at each Re of ``res`` (increasing, uniformly
    spaced, at least 3); the misfit e(Re)^2 = mean (u - u_Re)^2 + mean (v - v_Re)^2 is
    minimised by the parabola through the best grid point and its neighbours. A scheme
    whose only error is an excess viscosity nu_num fits Re_eff = U L / (nu + nu_num) with a
    small residual; the residual is the part of the error that no Reynolds number explains.
    Returns ``re_eff``, the residual RMS ``u_rms`` / ``v_rms`` at the nearest Re of ``res``,
    and ``misfit`` (e at each Re).
    """
    from ..analysis import converged as fd

    res = np.asarray(res, float)
    steps = np.diff(res)
    if len(res) < 3 or np.any(steps <= 0) or not np.allclose(steps, steps[0]):
        raise ValueError(f"res must be at least 3 increasing, uniformly spaced Reynolds "
                         f"numbers, got res={res.tolist()!r}")
    s, u, v = (np.asarray(a, float) for a in (s, u, v))
    sols = fd.solve_cavity(n_fd, fd.continuation(res))
    du = [u - fd.centreline_u(sols[float(r)][0], s) for r in res]
    dv = [v - fd.centreline_v(sols[float(r)][0], s) for r in res]
    e2 = np.array([np.mean(a**2) + np.mean(b**2) for a, b in zip(du, dv)])
    k = int(np.clip(np.argmin(e2), 1, len(res) - 2))
    y0, y1, y2 = e2[k - 1:k + 2]
    curv = y0 - 2 * y1 + y2
    shift = 0.5 * (y0 - y2) / curv if curv > 0 else 0.0
    re_eff = float(res[k] + steps[0] * shift)
    if not res[0] <= re_eff <= res[-1]:
        raise ValueError(f"the best fit lies outside res={res.tolist()!r} (at Re about "
                         f"{re_eff:.0f}): widen the range")
    near = int(np.argmin(np.abs(res - re_eff)))
    return {"re_eff": re_eff, "u_rms": float(np.sqrt(np.mean(du[near] ** 2))),
            "v_rms": float(np.sqrt(np.mean(dv[near] ** 2))), "re_nearest": float(res[near]),
            "res": res.tolist(), "misfit": np.sqrt(e2).tolist()}


def re_range(start: float, stop: float, step: float) -> np.ndarray:
    """Reynolds numbers ``start`` to ``stop`` (included) by ``step``."""
    return np.arange(start, stop + 0.5 * step, step)


def effective_reynolds_of_run(run_dir, res=None, *, n_fd: int = 128) -> dict:
    """``effective_reynolds`` of a cavity job's ``centrelines.csv`` (time-averaged
    profiles); ``res`` None: 15 values from 0.7 to 1.05 times the run's Re. Adds the run's
    ``re`` and the excess viscosity ``nu_num = 1 / re_eff - 1 / re`` in units of U L."""
    run = pathlib.Path(run_dir)
    a = np.loadtxt(run / "centrelines.csv", delimiter=",", skiprows=2)
    re = json.loads((run / "run.json").read_text())["settings"]["re"]
    if res is None:
        if not re:
            raise ValueError(f"the run in {run_dir} is Stokes flow (re=0): no effective Re")
        res = np.linspace(0.7 * re, 1.05 * re, 15)
    out = effective_reynolds(a[:, 0], a[:, 1], a[:, 2], res, n_fd=n_fd)
    out.update(re=re, nu_num=(1.0 / out["re_eff"] - 1.0 / re) if re else None)
    return out


def _table(rows, first_col):
    head = (f"| {first_col} | u RMS | v RMS | u max | v max | centre dist | psi_min rel | "
            "Ghia u RMS | Ghia v RMS | steps | t_end | wall s |")
    lines = [head, "|" + "---|" * 12]
    for name, r in rows:
        if r.get("converged_u_rms") is None:
            lines.append(f"| {name} | {r.get('status')} |" + " - |" * 10)
            continue
        lines.append(
            f"| {name} | {r['converged_u_rms']:.4f} | {r['converged_v_rms']:.4f} | "
            f"{r['converged_u_max']:.4f} | {r['converged_v_max']:.4f} | "
            f"{r['converged_vortex_distance']:.4f} | {100 * r['converged_psi_min_rel']:+.2f} % | "
            f"{r['ghia_u_rms'] if r['ghia_u_rms'] is not None else float('nan'):.4f} | "
            f"{r['ghia_v_rms'] if r['ghia_v_rms'] is not None else float('nan'):.4f} | "
            f"{r['n_steps']} | {r['t_end']:.4g} | {r['wall_s']:.0f} |")
    return "\n".join(lines) + "\n"


def budget(out_dir, *, variants=None, re: float = 100.0, nx: int = 50, log=print) -> dict:
    """The error budget (module docstring): ``budget.json`` and ``budget.md`` in ``out_dir``."""
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = {}
    for name in (variants or BUDGET):
        why, settings = BUDGET[name]
        row = _spawn({"re": re, "nx": nx, **settings}, out / _slug(name))
        rows[name] = {"why": why, **row}
        log(f"{name}: " + ", ".join(f"{k} {row.get(k)}" for k in
                                   ("status", "converged_u_rms", "converged_v_rms",
                                    "converged_psi_min_rel", "wall_s")))
    samp = sampling_error(re, nx)
    result = {"re": re, "nx": nx, "runs": rows, "sampling": samp}
    (out / "budget.json").write_text(json.dumps(result, indent=1))
    md = _table(list(rows.items()), "change from the default")
    md += (f"\nPost-processing alone (the converged field on the particles, analysed as a "
           f"run): u RMS {samp['u_rms']:.4f}, v RMS {samp['v_rms']:.4f}, centre "
           f"{samp['vortex_distance']:.4f}, psi_min {100 * samp['psi_min_rel']:+.2f} %.\n")
    (out / "budget.md").write_text(md)
    log(md)
    return result


def convergence(out_dir, *, configs=None, cases=CASES, log=print) -> dict:
    """Errors against the converged solution over ``cases`` ((re, nx) pairs) for each of
    ``configs`` (names in ``CONFIGS``): ``convergence.json``, ``convergence.md``,
    ``error_vs_time.png``; the observed order in dx between successive nx at each Re."""
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    result = {}
    for cname in (configs or CONFIGS):
        rows = []
        for re, nx in cases:
            row = _spawn({"re": re, "nx": nx, **CONFIGS[cname]},
                         out / f"{_slug(cname)}_re{re:g}_nx{nx}")
            rows.append(row)
            log(f"{cname} Re {re:g} nx {nx}: u RMS {row.get('converged_u_rms')}, v RMS "
                f"{row.get('converged_v_rms')}, {row.get('wall_s', 0):.0f} s")
        result[cname] = rows
    md = ""
    for cname, rows in result.items():
        md += f"\n### {cname}\n\n" + _table([(f"Re {r['re']:g}, nx {r['nx']}", r) for r in rows],
                                             "case")
        md += "\n" + _orders(rows) + "\n"
    (out / "convergence.json").write_text(json.dumps(result, indent=1))
    (out / "convergence.md").write_text(md)
    _plot(out / "error_vs_time.png", result)
    log(md)
    return result


def _orders(rows) -> str:
    """Observed order log(e1 / e2) / log(nx2 / nx1) of u and v RMS between successive nx."""
    lines = []
    for re in sorted({r["re"] for r in rows}):
        rs = sorted((r for r in rows if r["re"] == re and r.get("converged_u_rms")),
                    key=lambda r: r["nx"])
        for a, b in zip(rs, rs[1:]):
            k = np.log(b["nx"] / a["nx"])
            lines.append(f"Re {re:g}, nx {a['nx']} -> {b['nx']}: observed order u "
                         f"{np.log(a['converged_u_rms'] / b['converged_u_rms']) / k:.2f}, v "
                         f"{np.log(a['converged_v_rms'] / b['converged_v_rms']) / k:.2f}")
    return "\n".join(lines)


def _plot(path, result):

    from ..analysis.plotting import subplots

    fig, axes = subplots(1, 2, figsize=(10, 5))
    for cname, rows in result.items():
        for ax, key in zip(axes, ("converged_u_rms", "converged_v_rms")):
            for re in sorted({r["re"] for r in rows}):
                rs = sorted((r for r in rows if r["re"] == re and r.get(key)),
                            key=lambda r: r["wall_s"])
                if rs:
                    ax.loglog([r["wall_s"] for r in rs], [r[key] for r in rs], "o-",
                              label=f"{cname}, Re {re:g}")
    for ax, key in zip(axes, ("u", "v")):
        ax.set(xlabel="wall time [s] (2 CPU cores)", ylabel=f"{key} RMS vs converged",
               title=f"{key} on the centreline")
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()  # below the plots: inside, it hid lines
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=7)
    fig.tight_layout(rect=(0, 0.17, 1, 1))
    fig.savefig(path, dpi=120)


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name).strip("_").lower()


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--one", nargs=2, metavar=("SETTINGS_JSON", "OUT"))
    a = ap.parse_args(argv)
    print(json.dumps(run_one(json.loads(a.one[0]), a.one[1])))


if __name__ == "__main__":
    main()
