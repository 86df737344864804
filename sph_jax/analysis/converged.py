"""A converged lid-driven-cavity reference, computed here: finite differences + Richardson.

The SPH cavity is judged against this, not against Ghia et al. (1982), whose tables are a
129 x 129 solution of their own (their v is ~3 % low near the walls at Re = 100). The
solver is independent of the SPH engine: numpy and scipy only.

Method. Steady streamfunction-vorticity equations on the unit square, lid at y = 1 moving
in +x with U = 1, psi < 0 in the primary (clockwise) vortex, u = psi_y, v = -psi_x,
omega = v_x - u_y (e.g. Ghia et al. 1982 eqs. 1-2):

    lap(psi) = -omega,        lap(omega) = Re (u omega_x + v omega_y),

second-order central differences on an N x N-cell grid; psi = 0 on the walls and Thom's
wall vorticity omega_w = -2 psi_1 / h^2 - 2 U_w / h (sign for the lid; Thom 1933; second
order overall, Huang & Wetton 1996 JCP 126:468). The coupled nonlinear system is solved
by Newton's method with a sparse LU (SuperLU; the factors are kept once the update is
below 1e-3, chord steps) and continuation in Re. Quantities are
extrapolated from grids N, 2N, 4N (Richardson, p = 2; the observed order and the change
between the two extrapolations are kept as the error estimate).

``python -m sph_jax.analysis.converged`` writes ``sph_jax/data/cavity_converged.csv``.
"""

from __future__ import annotations

import argparse
import time
from importlib import resources

import numpy as np
import scipy.interpolate as si
import scipy.optimize as so
import scipy.sparse as sp
import scipy.sparse.linalg as spl

__all__ = ["solve_cavity", "continuation", "centreline_u", "centreline_v", "primary_vortex",
           "richardson", "richardson_rows", "converged_table", "REFERENCE_RES", "STATIONS"]

REFERENCE_RES = (0.0, 1.0, 10.0, 100.0, 400.0, 1000.0)
# Stations of the shipped table: every 1/64 (common nodes of all grids from 64 up) plus
# Ghia's and Botella & Peyret's positions (spline-interpolated on each grid, O(h^4)).
_GHIA_U_Y = (0.0547, 0.0625, 0.0703, 0.1016, 0.1719, 0.2813, 0.4531, 0.5, 0.6172, 0.7344,
             0.8516, 0.9531, 0.9609, 0.9688, 0.9766)
_GHIA_V_X = (0.0625, 0.0703, 0.0781, 0.0938, 0.1563, 0.2266, 0.2344, 0.5, 0.8047, 0.8594,
             0.9063, 0.9453, 0.9531, 0.9609, 0.9688)
_BOTELLA = (0.01, 0.02, 0.03, 0.04, 0.35, 0.68, 0.97, 0.98, 0.99, 0.995)
STATIONS = tuple(sorted(set(np.round(np.arange(65) / 64, 6)) | set(_GHIA_U_Y) | set(_GHIA_V_X)
                        | set(_BOTELLA)))


def _operators(n):
    """1-D interior-row difference operators on nodes 0..n, h = 1/n, as (n-1, n+1)."""
    h = 1.0 / n
    rows = np.arange(n - 1)
    d2 = sp.csr_matrix((np.tile([1.0, -2.0, 1.0], n - 1) / h**2,
                        (np.repeat(rows, 3), (rows[:, None] + np.arange(3)).ravel())),
                       shape=(n - 1, n + 1))
    d1 = sp.csr_matrix((np.tile([-1.0, 1.0], n - 1) / (2 * h),
                        (np.repeat(rows, 2), (rows[:, None] + np.array([0, 2])).ravel())),
                       shape=(n - 1, n + 1))
    ir = sp.csr_matrix((np.ones(n - 1), (rows, rows + 1)), shape=(n - 1, n + 1))
    return d1, d2, ir


def _thom(n, lid=1.0):
    """Wall vorticity as W psi_int + c on the full grid (corners unused), Thom's formula."""
    h = 1.0 / n
    m = n - 1
    full = lambda i, j: i * (n + 1) + j  # noqa: E731  (node (x index, y index))
    inner = lambda i, j: (i - 1) * m + (j - 1)  # noqa: E731
    r, c = [], []
    for k in range(1, n):
        for wall, adj in (((0, k), (1, k)), ((n, k), (n - 1, k)),
                          ((k, 0), (k, 1)), ((k, n), (k, n - 1))):
            r.append(full(*wall))
            c.append(inner(*adj))
    w = sp.csr_matrix((np.full(len(r), -2.0 / h**2), (r, c)), shape=((n + 1) ** 2, m * m))
    c0 = np.zeros((n + 1) ** 2)
    c0[[full(k, n) for k in range(1, n)]] = -2.0 * lid / h
    return w, c0


class _System:
    """Residual and Jacobian of the discrete equations on an n x n-cell grid."""

    def __init__(self, n):
        d1, d2, ir = _operators(n)
        self.n = n
        self.lap = (sp.kron(d2, ir) + sp.kron(ir, d2)).tocsr()
        self.dx, self.dy = sp.kron(d1, ir).tocsr(), sp.kron(ir, d1).tocsr()
        self.p = sp.kron(ir, ir).T.tocsr()
        self.w, self.c0 = _thom(n)
        self.lap_p, self.lap_w = (self.lap @ self.p).tocsr(), (self.lap @ self.w).tocsr()
        self.dx_p, self.dy_p = (self.dx @ self.p).tocsr(), (self.dy @ self.p).tocsr()
        self.dx_w, self.dy_w = (self.dx @ self.w).tocsr(), (self.dy @ self.w).tocsr()

    def fields(self, z):
        m = (self.n - 1) ** 2
        psi, om = z[:m], z[m:]
        return self.p @ psi, self.p @ om + self.w @ psi + self.c0

    def residual(self, z, re):
        m = (self.n - 1) ** 2
        pf, wf = self.fields(z)
        conv = (self.dy @ pf) * (self.dx @ wf) - (self.dx @ pf) * (self.dy @ wf)
        return np.concatenate([self.lap @ pf + z[m:], self.lap @ wf - re * conv])

    def jacobian(self, z, re):
        m = (self.n - 1) ** 2
        pf, wf = self.fields(z)
        dg = sp.diags
        j21 = self.lap_w - re * (dg(self.dx @ wf) @ self.dy_p + dg(self.dy @ pf) @ self.dx_w
                                 - dg(self.dy @ wf) @ self.dx_p - dg(self.dx @ pf) @ self.dy_w)
        j22 = self.lap_p - re * (dg(self.dy @ pf) @ self.dx_p - dg(self.dx @ pf) @ self.dy_p)
        return sp.bmat([[self.lap_p, sp.identity(m)], [j21, j22]], format="csc")


def solve_cavity(n, res, *, guess=None, tol=1e-9, max_newton=30, verbose=False):
    """Steady cavity on an ``n x n``-cell grid at each Re in ``res`` (continuation, in order).

    ``guess``: an earlier result on any grid (``{re: (psi, omega)}``), interpolated onto
    this grid as the starting point at each Re it holds (grid sequencing: a fine grid then
    needs a few Newton steps per Re and no continuation). Returns ``{re: (psi, omega)}``,
    each ``(n+1, n+1)`` indexed [i_x, j_y] on nodes i/n. Raises ``RuntimeError`` if
    Newton's update does not fall below ``tol`` (relative, max-norm).
    """
    if n < 4 or n % 2:
        raise ValueError(f"n must be an even number of cells >= 4, got n={n!r}")
    sys_ = _System(n)
    z = np.zeros(2 * (n - 1) ** 2)
    out = {}
    for re in res:
        if guess and float(re) in guess:
            z = np.concatenate([_resample(f, n)[1:-1, 1:-1].ravel() for f in guess[float(re)]])
        lu, step = None, np.inf
        for it in range(max_newton):
            if lu is None or step > 1e-3:  # near the solution keep the factors (chord steps)
                lu = spl.splu(sys_.jacobian(z, re))
            dz = lu.solve(-sys_.residual(z, re))
            z = z + dz
            step = np.max(np.abs(dz)) / max(1.0, np.max(np.abs(z)))
            if verbose:
                print(f"  n={n} Re={re:g} newton {it}: |dz|/|z|={step:.2e}", flush=True)
            if step < tol:
                break
        else:
            raise RuntimeError(f"Newton did not converge at n={n}, Re={re}: |dz|/|z|={step:.2e}")
        out[float(re)] = tuple(f.reshape(n + 1, n + 1) for f in sys_.fields(z))
    return out


def _resample(field, n):
    """A node field of any grid, bicubic-interpolated onto nodes i/n."""
    g0, g = np.linspace(0, 1, field.shape[0]), np.linspace(0, 1, n + 1)
    return si.RectBivariateSpline(g0, g0, field, kx=3, ky=3)(g, g)


def centreline_u(psi, s):
    """u = psi_y on x = 1/2 at positions ``s`` (central differences, cubic spline)."""
    n = psi.shape[0] - 1
    col = psi[n // 2]
    u = np.empty(n + 1)
    u[1:-1] = (col[2:] - col[:-2]) * n / 2
    u[0], u[-1] = 0.0, 1.0
    return si.CubicSpline(np.linspace(0, 1, n + 1), u)(s)


def centreline_v(psi, s):
    """v = -psi_x on y = 1/2 at positions ``s``."""
    n = psi.shape[0] - 1
    row = psi[:, n // 2]
    v = np.zeros(n + 1)
    v[1:-1] = -(row[2:] - row[:-2]) * n / 2
    return si.CubicSpline(np.linspace(0, 1, n + 1), v)(s)


def primary_vortex(psi):
    """``(xc, yc, psi_min)`` of the primary vortex: bicubic spline minimum near the grid min."""
    n = psi.shape[0] - 1
    i, j = np.unravel_index(np.argmin(psi), psi.shape)
    lo_i, lo_j = max(i - 4, 0), max(j - 4, 0)
    g = np.linspace(0, 1, n + 1)
    gi, gj = g[lo_i:i + 5], g[lo_j:j + 5]
    spl_ = si.RectBivariateSpline(gi, gj, psi[lo_i:i + 5, lo_j:j + 5], kx=3, ky=3)
    r = so.minimize(lambda q: spl_(q[0], q[1])[0, 0], [g[i], g[j]], method="Nelder-Mead",
                    options={"xatol": 1e-10, "fatol": 1e-14, "maxiter": 4000})
    return float(r.x[0]), float(r.x[1]), float(r.fun)


def richardson(f1, f2, f3):
    """Extrapolate values on grids h, h/2, h/4 (p = 2).

    Returns ``(value, error_estimate, observed_order)``: the value from the two finest;
    the estimate |value - the value from the two coarsest| (the coarser extrapolation's
    own error, so an upper estimate of the finer one's while the order holds).
    """
    f1, f2, f3 = (np.asarray(f, float) for f in (f1, f2, f3))
    ext_fine, ext_coarse = f3 + (f3 - f2) / 3, f2 + (f2 - f1) / 3
    err = np.abs(ext_fine - ext_coarse)
    with np.errstate(divide="ignore", invalid="ignore"):
        order = np.log2(np.abs(f2 - f1) / np.abs(f3 - f2))
    return ext_fine, err, order


def converged_table(grids=(128, 256, 512), res=REFERENCE_RES, verbose=True):
    """Rows (dicts) of the reference table: per Re, u(y) and v(x) at ``STATIONS`` and the
    vortex (quantity = "xc", "yc", "psi_min"), each with its Richardson error and order,
    and the finest grid's value."""
    s = np.asarray(STATIONS)
    per_grid, guess = {}, None
    for n in grids:
        t0 = time.perf_counter()
        seq = continuation(res) if guess is None else [float(r) for r in res]
        per_grid[n] = guess = solve_cavity(n, seq, guess=guess, verbose=verbose)
        if verbose:
            print(f"grid {n}: {time.perf_counter() - t0:.1f} s", flush=True)
    rows = []
    for re in res:
        psis = [per_grid[n][float(re)][0] for n in grids]
        quantities = {("u", "x=0.5"): [centreline_u(p, s) for p in psis],
                      ("v", "y=0.5"): [centreline_v(p, s) for p in psis]}
        vort = [primary_vortex(p) for p in psis]
        for k, name in enumerate(("xc", "yc", "psi_min")):
            quantities[(name, None)] = [np.array([v[k]]) for v in vort]
        rows += richardson_rows(re, quantities, s)
    return rows


def richardson_rows(re, quantities, stations):
    """Table rows from ``{(quantity, line): [values on grids h, h/2, h/4]}``: profiles
    (values at ``stations``) and scalars (a line of None, one value, position NaN)."""
    rows = []
    for (q, line), vals in quantities.items():
        val, err, order = richardson(*vals)
        pos = stations if line is not None else [np.nan]
        for k, position in enumerate(pos):
            rows.append({"re": float(re), "quantity": q, "position": float(position),
                         "value": float(val[k]), "error": float(err[k]),
                         "order": float(order[k]), "finest": float(vals[-1][k])})
    return rows


def continuation(res):
    """The Re sequence actually solved: ``res`` with steps of at most x2 (from Re = 10)."""
    seq = [0.0]
    for re in sorted(float(r) for r in res):
        while re > max(2.0 * seq[-1], 10.0):
            seq.append(max(2.0 * seq[-1], 10.0))
        if re > seq[-1]:
            seq.append(re)
    return seq


def write_table(rows, path, header):
    """The rows as the shipped CSV: ``header`` (one comment line), then the columns."""
    cols = ("re", "quantity", "position", "value", "error", "order", "finest")
    with open(path, "w") as f:
        f.write(f"# {header}\n" + ",".join(cols) + "\n")
        for r in rows:
            f.write(",".join(f"{r[c]:.10g}" if c != "quantity" else r[c] for c in cols) + "\n")


def table_main(argv, *, description, table, grids, filename, header):
    """The command line of a reference solver: ``--grids A B C --out PATH`` (default the
    package's ``filename``); ``table(grids)`` gives the rows, ``header(grids)`` the comment."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--grids", type=int, nargs=3, default=grids)
    ap.add_argument("--out", default=str(resources.files("sph_jax.data").joinpath(filename)))
    a = ap.parse_args(argv)
    rows = table(tuple(a.grids))
    write_table(rows, a.out, header(a.grids))
    print(f"wrote {a.out} ({len(rows)} rows)")


def main(argv=None):
    table_main(argv, description=__doc__.splitlines()[0], table=converged_table,
               grids=(128, 256, 512), filename="cavity_converged.csv",
               header=lambda g: (f"Converged lid-driven cavity (sph_jax.analysis.converged): "
                                 f"2nd-order FD streamfunction-vorticity, Thom walls, Newton; "
                                 f"Richardson from grids {'/'.join(map(str, g))}; error = "
                                 f"Richardson estimate"))


if __name__ == "__main__":
    main()
