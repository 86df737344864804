"""Post-processing of cavity runs: centrelines, streamfunction, vortex centre, errors.

Velocities at points come from ``interpolation.sample_velocity``: profiles, the vortex
centre and psi_min from its quadratic moving-least-squares fit (``SAMPLING_ORDER``; the
Shepard average smooths the lid boundary layer by ~0.002 U at h = dx), the plotted
velocity grid and streamfunction from the cheaper Shepard average.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from ..engine.validation import check_dim
from .interpolation import extend_walls, sample_velocity, sampler
from .references import reference_profiles, vortex_centres

SAMPLING_ORDER = 2
GRID_FRAMES = 16

__all__ = ["centrelines", "streamfunction", "psi_at", "SAMPLING_ORDER", "sample_mean", "extender",
           "vortex_centre", "stagnation_point", "profile_errors", "analyse_cavity", "velocity_grid",
           "strip_profile", "sample_centreline"]


def centrelines(scene, states, params, y_points, x_points, *, length=1.0,
                order=SAMPLING_ORDER, extended=False):
    """u(y) on x = L/2 and v(x) on y = L/2, averaged over ``states`` (list or one state),
    sampled with ``sample_velocity(order=order)`` (``extended``: the states come from
    ``interpolation.extend_walls``).

    Returns ``(u, v)`` numpy arrays in units of the state, at the given positions
    (in units of ``length``).
    """
    check_dim(scene, "analysis.cavity.centrelines (the square cavity's)")
    states = states if isinstance(states, (list, tuple)) else [states]
    yp = np.asarray(y_points) * length
    xp = np.asarray(x_points) * length
    pu = np.stack([np.full_like(yp, 0.5 * length), yp], 1)
    pv = np.stack([xp, np.full_like(xp, 0.5 * length)], 1)
    acc = sample_mean(scene, states, params, np.concatenate([pu, pv]), order, extended)
    return acc[: len(yp), 0], acc[len(yp):, 1]


def sample_mean(scene, states, params, pts, order, extended, block=512):
    """Frame-averaged ``sample_velocity`` at ``pts`` ``(M, dim)``, the points padded to a
    multiple of ``block`` so that profiles, stations and quadrature points share one
    compilation per scene."""
    m = len(pts)
    pad = np.concatenate([pts, np.repeat(pts[-1:], -m % block, axis=0)]) if m else pts
    f = sampler(scene, order, extended)
    q = jnp.asarray(pad.astype(np.asarray(states[0].x).dtype))
    acc = np.zeros((len(pad), pts.shape[1] if pts.ndim == 2 else scene.dim))
    for s in states:
        acc += np.asarray(f(s, params, q))
    if not np.all(np.isfinite(acc)):
        raise ValueError(f"the sampled velocities are not finite: a frame holds NaN, or the grid "
                         f"cannot hold every particle in reach (a cell over Scene.cell_capacity = "
                         f"{scene.cell_capacity}, or support x h = "
                         f"{scene.support * float(params.h):.6g} past Scene.cutoff = "
                         f"{scene.cutoff:.6g}; interpolation._reach)")
    return acc[:m] / len(states)


def strip_profile(scene, states, params, positions, *, component, dx, width=1.0, degree=8,
                  length=1.0):
    """The thesis's centreline sampling (its section 6.2, Figures 16-17).

    Fluid particles within a strip of ``width`` particle spacings ``dx`` about the
    centreline (x = L/2 for ``component="u"``, y = L/2 for ``"v"``), pooled over
    ``states``, and a least-squares polynomial of ``degree`` in the coordinate
    along the line, evaluated at ``positions`` (in units of ``length``). The
    thesis does not give its degree; 8 follows the Re = 100 profile's lid
    boundary layer to about 0.01 U. Returns ``(values (M,), n_particles)``.
    """
    states = states if isinstance(states, (list, tuple)) else [states]
    across, along, comp = (0, 1, 0) if component == "u" else (1, 0, 1)
    nf = scene.n_fluid
    s_all, f_all = [], []
    for st in states:
        x, v = np.asarray(st.x[:nf]), np.asarray(st.v[:nf])
        near = np.abs(x[:, across] - 0.5 * length) <= 0.5 * width * dx * (1 + 1e-9)
        s_all.append(x[near, along] / length)
        f_all.append(v[near, comp])
    s, f = np.concatenate(s_all), np.concatenate(f_all)
    if len(s) <= degree:
        raise ValueError(f"strip of width {width} dx holds {len(s)} particles, fewer than "
                         f"degree + 1 = {degree + 1}; widen it or lower the degree")
    poly = np.polynomial.Polynomial.fit(s, f, degree)
    return poly(np.asarray(positions, float)), len(s)


def sample_centreline(scene, states, params, positions, *, component, method="sph", dx=None,
                      length=1.0, **strip):
    """``component`` ("u" on x = L/2, "v" on y = L/2) at ``positions`` / L.

    ``method="sph"`` (default): Shepard-normalised SPH interpolation with the
    walls' mirrored velocity (``sample_velocity``); ``"strip"``: the thesis's
    strip and least-squares fit (``strip_profile``, needs ``dx``).
    """
    if method == "strip":
        return strip_profile(scene, states, params, positions, component=component, dx=dx,
                             length=length, **strip)[0]
    if method != "sph":
        raise ValueError(f"method must be 'sph' or 'strip', got method={method!r}")
    none = np.zeros(0)  # only the requested line: the other one is not sampled at all
    u, v = centrelines(scene, states, params, *((positions, none) if component == "u"
                                                else (none, positions)), length=length)
    return u if component == "u" else v


def velocity_grid(scene, states, params, n_grid=101, *, length=1.0, extended=False):
    """Time-averaged (u, v) on an ``n_grid x n_grid`` node grid over [0, L]^2 (Shepard)."""
    check_dim(scene, "analysis.cavity.velocity_grid")
    states = states if isinstance(states, (list, tuple)) else [states]
    g = np.linspace(0.0, length, n_grid)
    xx, yy = np.meshgrid(g, g, indexing="ij")
    pts = jnp.asarray(np.stack([xx.ravel(), yy.ravel()], 1))
    f = sampler(scene, 0, extended)
    acc = np.zeros((len(pts), 2))
    for s in states:
        for k in range(0, len(pts), 4096):
            acc[k:k + 4096] += np.asarray(f(s, params, pts[k:k + 4096]))
    acc /= len(states)
    return g, acc[:, 0].reshape(xx.shape), acc[:, 1].reshape(xx.shape)


def streamfunction(g, u, v):
    """psi on the node grid ``g`` from u = dpsi/dy, v = -dpsi/dx, psi = 0 on the walls.

    Integrates u upward from the bottom wall and -v rightward from the left wall
    (trapezoidal rule) and averages the two estimates. ``u``, ``v``: ``(nx, ny)``
    indexed [i_x, j_y]. Returns psi ``(nx, ny)``.
    """
    dy = np.diff(g)
    psi_y = np.concatenate([np.zeros((u.shape[0], 1)),
                            np.cumsum(0.5 * (u[:, 1:] + u[:, :-1]) * dy, axis=1)], axis=1)
    psi_x = -np.concatenate([np.zeros((1, v.shape[1])),
                             np.cumsum(0.5 * (v[1:] + v[:-1]) * dy[:, None], axis=0)], axis=0)
    return 0.5 * (psi_x + psi_y)


def vortex_centre(g, psi):
    """Location and value of min psi, refined by a quadratic fit on the 3x3 stencil."""
    i, j = np.unravel_index(np.argmin(psi[1:-1, 1:-1]), (psi.shape[0] - 2, psi.shape[1] - 2))
    i, j = i + 1, j + 1
    h = g[1] - g[0]
    p = psi[i - 1:i + 2, j - 1:j + 2]
    fx = (p[2, 1] - p[0, 1]) / (2 * h)
    fy = (p[1, 2] - p[1, 0]) / (2 * h)
    fxx = (p[2, 1] - 2 * p[1, 1] + p[0, 1]) / h**2
    fyy = (p[1, 2] - 2 * p[1, 1] + p[1, 0]) / h**2
    fxy = (p[2, 2] - p[2, 0] - p[0, 2] + p[0, 0]) / (4 * h**2)
    hess = np.array([[fxx, fxy], [fxy, fyy]])
    try:
        step = -np.linalg.solve(hess, [fx, fy])
    except np.linalg.LinAlgError:
        step = np.zeros(2)
    if np.any(np.abs(step) > h):
        step = np.zeros(2)
    psi_min = p[1, 1] + 0.5 * (fx * step[0] + fy * step[1])
    return (float(g[i] + step[0]), float(g[j] + step[1])), float(psi_min)


def psi_at(scene, states, params, point, *, order=SAMPLING_ORDER, n_quad=48, extended=False):
    """psi at ``point`` = integral of u(x_p, y) dy from the bottom wall (psi = 0 there) to
    y_p, Gauss-Legendre with ``n_quad`` points, u frame-averaged over ``states``."""
    states = states if isinstance(states, (list, tuple)) else [states]
    xq, wq = np.polynomial.legendre.leggauss(n_quad)
    y0 = float(scene.fluid_lo[1]) if scene.fluid_lo is not None else 0.0  # the bottom wall
    yq = y0 + 0.5 * (point[1] - y0) * (xq + 1.0)
    pts = np.stack([np.full_like(yq, point[0]), yq], 1)
    u = sample_mean(scene, states, params, pts, order, extended)[:, 0]
    return float(0.5 * (point[1] - y0) * np.sum(wq * u))


def stagnation_point(scene, states, params, guess, *, iters=12, order=SAMPLING_ORDER,
                     extended=False, tol=1e-7):
    """Vortex centre as the zero of the time-averaged interpolated velocity.

    The extremum of psi is where u = dpsi/dy and v = -dpsi/dx both vanish;
    Newton's method on the SPH-interpolated (u, v) (Jacobian by ``jax.jacfwd``)
    locates it without the grid quantisation and the integration error of psi.
    Stops after ``iters`` steps or a step below ``tol`` h. Returns the point ``(dim,)``,
    or ``guess`` if Newton leaves its neighbourhood.
    """
    states = states if isinstance(states, (list, tuple)) else [states]
    stacked = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *states)
    newton = _newton_step(scene, order, extended)
    g0 = jnp.asarray(guess, states[0].x.dtype)
    p = g0
    for _ in range(iters):
        p, last = newton(stacked, params, p), p
        if float(jnp.max(jnp.abs(p - last))) < tol * float(params.h):
            break
    ok = bool(jnp.all(jnp.isfinite(p))) and float(jnp.linalg.norm(p - g0)) < 2 * float(params.h)
    return np.asarray(p) if ok else np.asarray(g0)


@functools.lru_cache(maxsize=32)
def extender(scene):
    """``interpolation.extend_walls`` jitted per scene."""
    return jax.jit(lambda s, prm: extend_walls(scene, s, prm))


@functools.lru_cache(maxsize=32)
def _newton_step(scene, order, extended):
    """One Newton step towards the zero of the frame-averaged velocity, jitted per scene."""
    def mean_v(stacked, prm, p):
        f = jax.vmap(lambda s: sample_velocity(scene, s, prm, p[None], order=order,
                                               extended=extended)[0])
        return jnp.mean(f(stacked), axis=0)

    def step(stacked, prm, p):
        jac = jax.jacfwd(lambda q: mean_v(stacked, prm, q))(p)
        return p - jnp.linalg.solve(jac, mean_v(stacked, prm, p))

    return jax.jit(step)


def profile_errors(ref, own):
    """RMS and max abs difference over the finite reference values."""
    ok = np.isfinite(ref)
    d = np.asarray(own)[ok] - np.asarray(ref)[ok]
    return {"rms": float(np.sqrt(np.mean(d**2))), "max": float(np.max(np.abs(d)))}


def analyse_cavity(scene, states, params, *, re, length=1.0, lid_velocity=1.0, n_grid=101,
                   order=SAMPLING_ORDER):
    """Centrelines, vortex centre, psi_min and errors against the references at ``re``.

    ``states``: frames to average (e.g. the last saved ones); ``order``: the sampling
    (``interpolation.sample_velocity``) of profiles, centre and psi_min. Velocities are
    scaled by ``lid_velocity``, positions by ``length``, psi by both.
    Returns a dict (numpy / float values), with ``errors`` holding
    ``{ref}_{u|v}_{rms|max}`` for each reference (``converged`` first, at Ghia's
    stations: ``references.converged``), ``converged_vortex_distance`` and
    ``converged_psi_min_rel`` ((psi_min - ref) / |ref|, > 0: too weak), and
    ``vortex_distance`` to the published centre (Ghia's at Re = 100) where one exists.
    """
    check_dim(scene, "analysis.cavity.analyse_cavity (the square cavity's)")
    refs = reference_profiles(re)
    states = states if isinstance(states, (list, tuple)) else [states]
    # each frame's wall extension once for all the samples below
    extend = extender(scene)
    states = [extend(s, params) for s in states]
    fine = np.linspace(0.0, 1.0, 201)
    # the fine profiles and every reference's stations in one sample per frame (470 points
    # at Ghia's 17 + 17 stations: one 512-point block, where a call per line set took three)
    ys_all = [fine] + [ref["u"][0] for ref in refs.values()]
    xs_all = [fine] + [ref["v"][0] for ref in refs.values()]
    u_all, v_all = centrelines(scene, states, params, np.concatenate(ys_all),
                               np.concatenate(xs_all), length=length, order=order, extended=True)
    u_all = np.split(u_all / lid_velocity, np.cumsum([len(y) for y in ys_all])[:-1])
    v_all = np.split(v_all / lid_velocity, np.cumsum([len(x) for x in xs_all])[:-1])
    out = {"fine": {"s": fine, "u": u_all[0], "v": v_all[0]}, "sampling_order": int(order)}
    errors = {}
    for k, (name, ref) in enumerate(refs.items(), start=1):
        (ys, ur), (xs, vr) = ref["u"], ref["v"]
        u, v = u_all[k], v_all[k]
        out[name] = {"y": ys, "u_ref": ur, "u": u, "x": xs, "v_ref": vr, "v": v}
        for comp, r, o in (("u", ur, u), ("v", vr, v)):
            e = profile_errors(r, o)
            errors[f"{name}_{comp}_rms"] = e["rms"]
            errors[f"{name}_{comp}_max"] = e["max"]
    # the plotted field (and Newton's first guess) from at most GRID_FRAMES frames spread
    # over the window: 1e4 points per frame
    every = max(1, -(-len(states) // GRID_FRAMES))
    g, ug, vg = velocity_grid(scene, states[::every], params, n_grid, length=length,
                              extended=True)
    psi = streamfunction(g / length, ug / lid_velocity, vg / lid_velocity)
    centre_grid, psi_min_grid = vortex_centre(g / length, psi)
    centre_l = stagnation_point(scene, states, params, np.asarray(centre_grid) * length,
                                order=order, extended=True)
    centre = tuple(float(c) for c in centre_l / length)
    psi_min = psi_at(scene, states, params, centre_l, order=order,
                     extended=True) / (length * lid_velocity)
    out["vortex_centre_grid"] = centre_grid
    out.update(grid=g / length, ugrid=ug / lid_velocity, vgrid=vg / lid_velocity, psi=psi,
               vortex_centre=centre, psi_min=psi_min, psi_min_grid=psi_min_grid)
    if "converged" in refs:
        xc, yc, pm = refs["converged"]["vortex"]
        errors["converged_vortex_distance"] = float(np.hypot(centre[0] - xc, centre[1] - yc))
        errors["converged_psi_min_rel"] = float((psi_min - pm) / abs(pm))
    refc = [r for r in vortex_centres() if r["re"] == float(re) and np.isfinite(r["yc"])]
    if refc:
        r0 = refc[0]
        errors["vortex_distance"] = float(np.hypot(centre[0] - r0["xc"], centre[1] - r0["yc"]))
        errors["vortex_reference"] = r0["source"]
    out["errors"] = errors
    return out
