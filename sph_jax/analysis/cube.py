"""Post-processing of lid-driven cube runs (``cases.cavity.setup(dim=3)``).

The cube is [0, L]^3 with the lid y = L moving along +x; z is the spanwise axis, and the
flow is symmetric about the mid-plane z = L/2: u(x, y, z) = u(x, y, L - z),
w(x, y, z) = -w(x, y, L - z). Velocities at points come from ``interpolation.sample_velocity``
with the walls' extension (as the square cavity's analysis: quadratic moving least squares,
``analysis.cavity.SAMPLING_ORDER``), averaged over frames.

* ``midplane_centrelines``: u(y) on x = z = L/2 and v(x) on y = z = L/2 (the lines the
  published cube tables use, e.g. Albensoeder & Kuhlmann 2005 at Re = 1000);
* ``symmetry_error``: the largest departure from the mirror symmetry on the lines
  z = L/4 and 3L/4, in units of U;
* ``midplane_slice``: (u, v) on a grid of the plane z = L/2, for the slice figure;
* ``analyse_cube``: all of these and, where ``references.CUBE_CONVERGED_RES`` holds the
  Reynolds number, the errors against our converged cube (``analysis.converged_cube``):
  no published cube table is shipped (see that module).
"""

from __future__ import annotations

import numpy as np

from ..engine.validation import check_dim
from . import references
from .cavity import GRID_FRAMES, SAMPLING_ORDER, extender, profile_errors, sample_mean
from .converged_cube import EXTREMA

__all__ = ["midplane_centrelines", "symmetry_error", "midplane_slice", "reference_errors",
           "analyse_cube"]


def _lines(s, length, z):
    """Points ``(2M, 3)``: x = L/2 along y, then y = L/2 along x, both at height z."""
    half, zz = np.full_like(s, 0.5 * length), np.full_like(s, z)
    return np.concatenate([np.stack([half, s, zz], 1), np.stack([s, half, zz], 1)])


def midplane_centrelines(scene, states, params, positions, *, length=1.0,
                         order=SAMPLING_ORDER):
    """u(y) on x = z = L/2 and v(x) on y = z = L/2 at ``positions`` (units of L), averaged
    over ``states`` (already extended by ``interpolation.extend_walls``). Returns numpy
    ``(u, v)`` in the state's velocity units."""
    check_dim(scene, "analysis.cube.midplane_centrelines", dims=(3,))
    s = np.asarray(positions, float) * length
    vel = sample_mean(scene, states, params, _lines(s, length, 0.5 * length), order, True)
    return vel[: len(s), 0], vel[len(s):, 1]


def symmetry_error(scene, states, params, *, length=1.0, n=21, order=SAMPLING_ORDER):
    """max |u(z) - u(L - z)|, |v(z) - v(L - z)|, |w(z) + w(L - z)| over the two centreline
    directions at z = L/4 and 3L/4 (``n`` points each), in the states' velocity units."""
    check_dim(scene, "analysis.cube.symmetry_error", dims=(3,))
    s = np.linspace(0.05, 0.95, n) * length
    lo = sample_mean(scene, states, params, _lines(s, length, 0.25 * length), order, True)
    hi = sample_mean(scene, states, params, _lines(s, length, 0.75 * length), order, True)
    return float(np.max(np.abs(lo * np.array([1.0, 1.0, -1.0]) - hi)))


def midplane_slice(scene, states, params, *, length=1.0, n_grid=33, order=SAMPLING_ORDER):
    """(g, u, v): node coordinates ``(n_grid,)`` and u, v ``(n_grid, n_grid)`` (indexed
    [x, y]) on the plane z = L/2."""
    check_dim(scene, "analysis.cube.midplane_slice", dims=(3,))
    g = np.linspace(0.0, length, n_grid)
    xx, yy = np.meshgrid(g, g, indexing="ij")
    pts = np.stack([xx.ravel(), yy.ravel(), np.full(xx.size, 0.5 * length)], 1)
    vel = sample_mean(scene, states, params, pts, order, True)
    return g, vel[:, 0].reshape(xx.shape), vel[:, 1].reshape(xx.shape)


def reference_errors(scene, states, params, re, *, length=1.0, lid_velocity=1.0):
    """Errors against the converged cube at ``re`` (``references.cube_converged``), or {}
    where it is not tabulated: ``converged_{u|v}_{rms|max}`` over the interior stations
    (every L/32, walls left out: their values are imposed); ``analyse_cube`` adds
    ``converged_<extremum>_diff`` (own minus reference) for u_min, v_max, v_min and their
    positions. ``states`` already
    extended; velocities in units of ``lid_velocity``."""
    if re is None or float(re) not in references.CUBE_CONVERGED_RES:
        return {}
    ref = references.cube_converged(float(re))
    (ys, ur), (_, vr) = ref["u"], ref["v"]  # the same stations for v(x)
    inner = (ys > 0) & (ys < 1)
    u, v = midplane_centrelines(scene, states, params, ys[inner], length=length)
    errors = {"reference": "converged cube (analysis.converged_cube)",
              "stations": ys[inner], "u": u / lid_velocity, "v": v / lid_velocity,
              "u_ref": ur[inner], "v_ref": vr[inner]}
    for comp, r, o in (("u", ur[inner], u), ("v", vr[inner], v)):
        e = profile_errors(r, o / lid_velocity)
        errors[f"converged_{comp}_rms"], errors[f"converged_{comp}_max"] = e["rms"], e["max"]
    return errors


def analyse_cube(scene, states, params, *, re=None, length=1.0, lid_velocity=1.0,
                 n_points=101):
    """Mid-plane centrelines (``fine``: u(y), v(x) at ``n_points``, averaged over ``states``),
    their extrema, the symmetry error and the mid-plane slice (from at most
    ``analysis.cavity.GRID_FRAMES`` of the states), velocities in units of ``lid_velocity``;
    ``errors`` against the converged cube at ``re`` where it exists (``reference_errors``)."""
    check_dim(scene, "analysis.cube.analyse_cube", dims=(3,))
    states = states if isinstance(states, (list, tuple)) else [states]
    extend = extender(scene)
    states = [extend(s, params) for s in states]
    s = np.linspace(0.0, 1.0, n_points)
    u, v = midplane_centrelines(scene, states, params, s, length=length)
    u, v = u / lid_velocity, v / lid_velocity
    # the slice and the symmetry check from at most GRID_FRAMES frames spread over the window
    few = states[::max(1, -(-len(states) // GRID_FRAMES))]
    g, gu, gv = midplane_slice(scene, few, params, length=length)
    out = {"fine": {"s": s, "u": u, "v": v},
           "u_min": float(u.min()), "y_at_u_min": float(s[u.argmin()]),
           "v_max": float(v.max()), "x_at_v_max": float(s[v.argmax()]),
           "v_min": float(v.min()), "x_at_v_min": float(s[v.argmin()]),
           "symmetry_error": symmetry_error(scene, few, params, length=length)
           / lid_velocity,
           "grid": g / length, "ugrid": gu / lid_velocity, "vgrid": gv / lid_velocity}
    errors = reference_errors(scene, states, params, re, length=length,
                              lid_velocity=lid_velocity)
    if errors:
        ext = references.cube_converged(float(re))["extrema"]
        for name in EXTREMA:
            errors[f"converged_{name}_diff"] = out[name] - ext[name][0]
    out["errors"] = errors
    return out
