"""A converged lid-driven-cube reference, computed here: finite volumes + Richardson.

No published table of the cube's mid-plane centrelines at Re = 100 is held by the package
(published cube solutions, e.g. Ku, Hirsh & Taylor 1987 JCP 70:439, pseudospectral, and
Albensoeder & Kuhlmann 2005 JCP 206:536 at Re = 1000, could not be retrieved here and are
not reproduced from memory). So, as for the square cavity (``analysis.converged``), the SPH
cube is judged against a grid-converged solution computed independently of the SPH engine
(numpy and scipy only).

Method. The incompressible Navier-Stokes equations in the unit cube, lid y = 1 moving
along +x with U = 1, no slip on the other five faces, nu = 1/Re:

    du/dt + div(u u) = -grad p + nu lap(u),     div u = 0,

on a uniform staggered (MAC) grid of N^3 cells (Harlow & Welch 1965 Phys. Fluids 8:2182):
conservative central differences for div(u u) (face-averaged velocities, second order),
the 7-point Laplacian, wall values imposed through ghost cells (u_ghost = 2 U_wall -
u_inside, second order). Explicit Euler in time with Chorin's projection (Chorin 1968
Math. Comp. 22:745): u* = u + dt (nu lap u - div(u u)), lap(phi) = div(u*)/dt with zero
normal flux (solved exactly by a type-II cosine transform), u = u* - dt grad(phi). At a
steady state u* - dt grad(phi) = u, i.e. the discrete steady equations hold exactly with
p = phi, whatever dt: the time stepping only finds the steady solution. A run stops when
max |du/dt| < ``tol``.

Quantities (u(y) on x = z = 1/2, v(x) on y = z = 1/2, and their extrema) are extrapolated
from grids N, 2N, 4N (``analysis.converged.richardson``, p = 2; the change between the two
extrapolations is kept as the error estimate).

``python -m sph_jax.analysis.converged_cube`` writes ``sph_jax/data/cube_converged.csv``.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.fft as sf
import scipy.interpolate as si
import scipy.ndimage as nd
import scipy.optimize as so

from .converged import richardson_rows, table_main

__all__ = ["solve_cube", "midplane_profiles", "extrema", "converged_cube_table",
           "CUBE_RES", "CUBE_STATIONS", "EXTREMA"]

CUBE_RES = (100.0,)
CUBE_STATIONS = tuple(np.round(np.arange(33) / 32, 6))  # every 1/32, walls included
# the mid-plane extrema tabulated (and reported by analysis.cube and the cube job)
EXTREMA = ("u_min", "y_at_u_min", "v_max", "x_at_v_max", "v_min", "x_at_v_min")


def _pad(a, axis_walls):
    """``a`` with one ghost layer on each axis in ``axis_walls`` ({axis: (lo, hi)} wall
    values): ghost = 2 wall - inside, so the face average is the wall value; a wall value
    None is free slip, ghost = inside (zero normal derivative)."""
    pad = [(1, 1) if ax in axis_walls else (0, 0) for ax in range(3)]
    out = np.pad(a, pad)
    for ax, (lo, hi) in axis_walls.items():
        first, last = [slice(None)] * 3, [slice(None)] * 3
        g_lo, g_hi = [slice(None)] * 3, [slice(None)] * 3
        first[ax], last[ax], g_lo[ax], g_hi[ax] = 1, -2, 0, -1
        out[tuple(g_lo)] = out[tuple(first)] if lo is None else 2 * lo - out[tuple(first)]
        out[tuple(g_hi)] = out[tuple(last)] if hi is None else 2 * hi - out[tuple(last)]
    return out


class _Cube:
    """Rates of the discrete equations on an N^3 MAC grid (u (N+1,N,N), v (N,N+1,N),
    w (N,N,N+1), indexed [x, y, z]). ``slip_z``: the faces z = 0, 1 are free-slip planes
    instead of walls, so the square cavity's 2-D flow (w = 0, no z dependence) is the exact
    solution: the check against ``analysis.converged``."""

    def __init__(self, n, re, slip_z=False):
        self.h, self.nu = 1.0 / n, (1.0 / re if re > 0 else 1.0)
        self.z_wall = None if slip_z else 0.0
        self.inertia = re > 0  # Re = 0: Stokes flow (nu = 1, no advection)
        k = np.arange(n)
        lam = (2 * np.cos(np.pi * k / n) - 2) / self.h**2  # Neumann Laplacian, DCT-II
        self.eig = lam[:, None, None] + lam[None, :, None] + lam[None, None, :]
        self.eig[0, 0, 0] = 1.0

    def ghosts(self, u, v, w):
        # the lid (y = 1) moves with u = 1; every other wall is at rest
        zw = (self.z_wall, self.z_wall)
        up = _pad(u, {1: (0.0, 1.0), 2: zw})
        vp = _pad(v, {0: (0.0, 0.0), 2: zw})
        wp = _pad(w, {0: (0.0, 0.0), 1: (0.0, 0.0)})
        return up, vp, wp

    def rates(self, u, v, w):
        """(nu lap - div(u u)) at the interior faces, shapes (N-1,N,N), (N,N-1,N), (N,N,N-1)."""
        h, nu = self.h, self.nu
        up, vp, wp = self.ghosts(u, v, w)
        lap_u = ((u[2:] - 2 * u[1:-1] + u[:-2])
                 + (up[1:-1, 2:, 1:-1] - 2 * u[1:-1] + up[1:-1, :-2, 1:-1])
                 + (up[1:-1, 1:-1, 2:] - 2 * u[1:-1] + up[1:-1, 1:-1, :-2])) / h**2
        lap_v = ((vp[2:, 1:-1, 1:-1] - 2 * v[:, 1:-1] + vp[:-2, 1:-1, 1:-1])
                 + (v[:, 2:] - 2 * v[:, 1:-1] + v[:, :-2])
                 + (vp[1:-1, 1:-1, 2:] - 2 * v[:, 1:-1] + vp[1:-1, 1:-1, :-2])) / h**2
        lap_w = ((wp[2:, 1:-1, 1:-1] - 2 * w[:, :, 1:-1] + wp[:-2, 1:-1, 1:-1])
                 + (wp[1:-1, 2:, 1:-1] - 2 * w[:, :, 1:-1] + wp[1:-1, :-2, 1:-1])
                 + (w[:, :, 2:] - 2 * w[:, :, 1:-1] + w[:, :, :-2])) / h**2
        ru, rv, rw = nu * lap_u, nu * lap_v, nu * lap_w
        if not self.inertia:
            return ru, rv, rw
        # fluxes on cell centres (uu, vv, ww) and on edges (uv, uw, vw), face averages
        fxx = (0.5 * (u[1:] + u[:-1])) ** 2
        fyy = (0.5 * (v[:, 1:] + v[:, :-1])) ** 2
        fzz = (0.5 * (w[:, :, 1:] + w[:, :, :-1])) ** 2
        fxy = (0.25 * (up[:, :-1, 1:-1] + up[:, 1:, 1:-1])
               * (vp[:-1, :, 1:-1] + vp[1:, :, 1:-1]))  # (N+1, N+1, N)
        fxz = (0.25 * (up[:, 1:-1, :-1] + up[:, 1:-1, 1:])
               * (wp[:-1, 1:-1, :] + wp[1:, 1:-1, :]))  # (N+1, N, N+1)
        fyz = (0.25 * (vp[1:-1, :, :-1] + vp[1:-1, :, 1:])
               * (wp[1:-1, :-1, :] + wp[1:-1, 1:, :]))  # (N, N+1, N+1)
        ru -= ((fxx[1:] - fxx[:-1]) + (fxy[1:-1, 1:] - fxy[1:-1, :-1])
               + (fxz[1:-1, :, 1:] - fxz[1:-1, :, :-1])) / h
        rv -= ((fxy[1:, 1:-1] - fxy[:-1, 1:-1]) + (fyy[:, 1:] - fyy[:, :-1])
               + (fyz[:, 1:-1, 1:] - fyz[:, 1:-1, :-1])) / h
        rw -= ((fxz[1:, :, 1:-1] - fxz[:-1, :, 1:-1]) + (fyz[:, 1:, 1:-1] - fyz[:, :-1, 1:-1])
               + (fzz[:, :, 1:] - fzz[:, :, :-1])) / h
        return ru, rv, rw

    def project(self, u, v, w, dt):
        """Make (u, v, w) discretely divergence-free in place (zero-flux pressure)."""
        h = self.h
        div = (u[1:] - u[:-1] + v[:, 1:] - v[:, :-1] + w[:, :, 1:] - w[:, :, :-1]) / h
        phi_hat = sf.dctn(div / dt, type=2, norm="ortho", workers=-1) / self.eig
        phi_hat[0, 0, 0] = 0.0
        phi = sf.idctn(phi_hat, type=2, norm="ortho", workers=-1)
        u[1:-1] -= dt * (phi[1:] - phi[:-1]) / h
        v[:, 1:-1] -= dt * (phi[:, 1:] - phi[:, :-1]) / h
        w[:, :, 1:-1] -= dt * (phi[:, :, 1:] - phi[:, :, :-1]) / h


def solve_cube(n, re, *, guess=None, tol=1e-7, t_max=200.0, slip_z=False, verbose=False):
    """Steady cube at ``re`` on an ``n^3``-cell grid, marched to max |du/dt| < ``tol``.

    ``guess``: an earlier ``(u, v, w)`` on any grid, interpolated (trilinear) as the start;
    ``slip_z``: free-slip planes z = 0, 1 (the 2-D cavity; ``_Cube``).
    Returns ``(u, v, w)`` face velocities (module docstring). Raises ``RuntimeError`` if not
    steady by ``t_max``.
    """
    if n < 4 or n % 2:
        raise ValueError(f"n must be an even number of cells >= 4, got n={n!r}")
    if not re >= 0:
        raise ValueError(f"re must be >= 0, got re={re!r}")
    cube = _Cube(n, re, slip_z)
    shapes = ((n + 1, n, n), (n, n + 1, n), (n, n, n + 1))
    if guess is None:
        u, v, w = (np.zeros(s) for s in shapes)
    else:
        u, v, w = (nd.zoom(g, [a / b for a, b in zip(s, g.shape)], order=1, mode="nearest",
                           grid_mode=False) for g, s in zip(guess, shapes))
        u[[0, -1]] = 0.0
        v[:, [0, -1]] = 0.0
        w[:, :, [0, -1]] = 0.0
        cube.project(u, v, w, 1.0)
    # explicit Euler with central fluxes is stable for dt <= h^2 / (6 nu) (diffusion)
    # and dt <= 2 nu / U^2 (advection against diffusion; von Neumann), with margins
    dt = 0.8 * cube.h**2 / (6 * cube.nu)
    if cube.inertia:
        dt = min(dt, 0.5 * 2 * cube.nu, 0.5 * cube.h)
    t, step, t0 = 0.0, 0, time.perf_counter()
    while True:
        ru, rv, rw = cube.rates(u, v, w)
        check = (step + 1) % 50 == 0  # the steady test every 50 steps: copy only then
        u_old = u.copy() if check else None
        u[1:-1] += dt * ru
        v[:, 1:-1] += dt * rv
        w[:, :, 1:-1] += dt * rw
        cube.project(u, v, w, dt)
        t, step = t + dt, step + 1
        if check:
            rate = np.max(np.abs(u - u_old)) / dt
            if verbose and step % 1000 == 0:
                print(f"  n={n} Re={re:g} t={t:.2f} max|du/dt|={rate:.2e} "
                      f"({time.perf_counter() - t0:.0f} s)", flush=True)
            if rate < tol:
                return u, v, w
            if t > t_max or not np.isfinite(rate):
                raise RuntimeError(f"cube n={n} Re={re} not steady by t={t:.1f}: "
                                   f"max|du/dt|={rate:.2e}")


def midplane_profiles(u, v, s):
    """u(y) on x = z = 1/2 and v(x) on y = z = 1/2 at positions ``s`` (cubic splines
    through the cell values and the wall values)."""
    n = v.shape[0]
    c = (np.arange(n) + 0.5) / n
    ucol = 0.5 * (u[n // 2, :, n // 2 - 1] + u[n // 2, :, n // 2])  # x face, z average
    vrow = 0.5 * (v[:, n // 2, n // 2 - 1] + v[:, n // 2, n // 2])
    nodes = np.concatenate([[0.0], c, [1.0]])  # cell centres and the two walls
    return (si.CubicSpline(nodes, np.concatenate([[0.0], ucol, [1.0]]))(s),
            si.CubicSpline(nodes, np.concatenate([[0.0], vrow, [0.0]]))(s))


def extrema(u, v):
    """The ``EXTREMA`` (u_min, y_at_u_min, v_max, ...) of the mid-plane lines, in order."""
    out = []
    for comp, sign, lo, hi in (("u", 1, 0.05, 0.95), ("v", -1, 0.02, 0.6),
                               ("v", 1, 0.4, 0.98)):
        def f(s, comp=comp, sign=sign):
            pu, pv = midplane_profiles(u, v, np.atleast_1d(s))
            return sign * (pu if comp == "u" else pv)[0]
        grid = np.linspace(lo, hi, 200)
        s0 = grid[np.argmin([f(g) for g in grid])]
        r = so.minimize_scalar(f, bounds=(s0 - 0.01, s0 + 0.01), method="bounded",
                               options={"xatol": 1e-9})
        out += [sign * float(r.fun), float(r.x)]
    return tuple(out)


def converged_cube_table(grids=(16, 32, 64), res=CUBE_RES, verbose=True):
    """Rows (dicts) of the reference table: per Re, u(y) and v(x) at ``CUBE_STATIONS`` and
    the extrema, each with its Richardson value, error estimate and order, and the finest
    grid's value."""
    s = np.asarray(CUBE_STATIONS)
    rows = []
    for re in res:
        fields, guess = [], None
        for n in grids:
            t0 = time.perf_counter()
            guess = solve_cube(n, re, guess=guess, verbose=verbose)
            fields.append(guess)
            if verbose:
                print(f"Re {re:g} grid {n}: {time.perf_counter() - t0:.1f} s", flush=True)
        prof = [midplane_profiles(f[0], f[1], s) for f in fields]
        ext = [np.array(extrema(f[0], f[1])) for f in fields]
        quantities = {("u", "x=z=0.5"): [p[0] for p in prof],
                      ("v", "y=z=0.5"): [p[1] for p in prof]}
        for k, name in enumerate(EXTREMA):
            quantities[(name, None)] = [e[k:k + 1] for e in ext]
        rows += richardson_rows(re, quantities, s)
    return rows


def main(argv=None):
    table_main(argv, description=__doc__.splitlines()[0], table=converged_cube_table,
               grids=(16, 32, 64), filename="cube_converged.csv",
               header=lambda g: (f"Converged lid-driven cube (sph_jax.analysis.converged_cube)"
                                 f": 2nd-order MAC finite volumes, projection to steady state; "
                                 f"Richardson from grids {'/'.join(map(str, g))}; error = "
                                 f"Richardson estimate; lid y = 1 along +x, lines on the "
                                 f"mid-plane z = 0.5"))


if __name__ == "__main__":
    main()
