"""Published benchmark data shipped with the package (``sph_jax/data/``).

Sources (first line of each CSV): our converged finite-difference solution
(``cavity_converged.csv``, written by ``analysis.converged``: the reference every
cavity error is quoted against first); our converged finite-volume solution of the cube
(``cube_converged.csv``, ``analysis.converged_cube``); Ghia, Ghia & Shin 1982 JCP 48:387
Tables I-II; Botella & Peyret 1998 Comput. Fluids 27:421; primary vortex centres; the seed
thesis's Tables 1-21; the dam break's surge front measured by Koshizuka & Oka 1996 (Nucl.
Sci. Eng. 123:421, read from their figure). Two misprints in Ghia's Table I are masked (NaN):
Re = 3200, y = 0.4531 (printed -0.86636) and Re = 10000, y = 0.5 (printed +0.03111).
"""

from __future__ import annotations

import csv
import functools
from importlib import resources

import numpy as np

__all__ = ["converged", "cube_converged", "CUBE_CONVERGED_RES", "ghia", "botella_peyret",
           "vortex_centres", "seed_vortex_centres",
           "seed_centrelines", "dam_break_front",
           "reference_profiles", "converged_res", "CONVERGED_RES", "GHIA_RES", "SEED_RES",
           "GHIA_STATIONS_U", "GHIA_STATIONS_V"]

CONVERGED_RES = (0.0, 1.0, 10.0, 100.0, 400.0, 1000.0)  # analysis.converged.REFERENCE_RES
GHIA_STATIONS_U = (0.0, 0.0547, 0.0625, 0.0703, 0.1016, 0.1719, 0.2813, 0.4531, 0.5, 0.6172,
                   0.7344, 0.8516, 0.9531, 0.9609, 0.9688, 0.9766, 1.0)  # Ghia's Table I y
GHIA_STATIONS_V = (0.0, 0.0625, 0.0703, 0.0781, 0.0938, 0.1563, 0.2266, 0.2344, 0.5, 0.8047,
                   0.8594, 0.9063, 0.9453, 0.9531, 0.9609, 0.9688, 1.0)  # Ghia's Table II x
CUBE_CONVERGED_RES = (100.0,)  # analysis.converged_cube.CUBE_RES
GHIA_RES = (100, 1000, 3200, 5000, 7500, 10000)
SEED_RES = (0.0, 0.01, 0.1, 1.0, 10.0, 25.0, 40.0, 50.0, 100.0)  # thesis Tables 1-9
_MISPRINTS = {(3200, 0.4531), (10000, 0.5)}


def _rows(name):
    text = resources.files("sph_jax.data").joinpath(name).read_text()
    lines = [ln for ln in text.splitlines() if ln and not ln.startswith("#")]
    return list(csv.DictReader(lines))


def converged_res(re: float) -> float | None:
    """The tabulated converged Re that ``re`` stands for: itself, or 0 (Stokes) for re <= 0.01
    (Stokes flow to 4 digits, e.g. the vortex centre moves by < 1e-4 up to Re = 0.1); None."""
    re = float(re)
    if re in CONVERGED_RES:
        return re
    return 0.0 if 0 <= re <= 0.01 else None


@functools.cache
def converged(re: float, stations: str = "ghia") -> dict:
    """Our converged solution at ``re`` (``converged_res``; ``analysis.converged``).

    ``stations="ghia"``: Ghia's positions (Tables I-II); ``"all"``: every tabulated one
    (each 1/64 and Ghia's and Botella & Peyret's). Returns ``{"u": (y, u), "v": (x, v),
    "u_error": ..., "v_error": ..., "vortex": (xc, yc, psi_min), "vortex_error": (...)}``,
    errors being the Richardson estimates.
    """
    key = converged_res(re)
    if key is None:
        raise ValueError(f"re must be one of {CONVERGED_RES} (or <= 0.01 for Stokes flow) for "
                         f"the converged reference, got re={re!r}")
    if stations not in ("ghia", "all"):
        raise ValueError(f"stations must be 'ghia' or 'all', got stations={stations!r}")
    rows = [r for r in _rows("cavity_converged.csv") if float(r["re"]) == key]
    out = {}
    for comp, want in (("u", GHIA_STATIONS_U), ("v", GHIA_STATIONS_V)):
        sel = [r for r in rows if r["quantity"] == comp]
        if stations == "ghia":
            sel = [r for r in sel if any(abs(float(r["position"]) - w) < 1e-6 for w in want)]
        out[comp] = (np.array([float(r["position"]) for r in sel]),
                     np.array([float(r["value"]) for r in sel]))
        out[f"{comp}_error"] = np.array([float(r["error"]) for r in sel])
    vort = {r["quantity"]: r for r in rows if r["quantity"] in ("xc", "yc", "psi_min")}
    out["vortex"] = tuple(float(vort[q]["value"]) for q in ("xc", "yc", "psi_min"))
    out["vortex_error"] = tuple(float(vort[q]["error"]) for q in ("xc", "yc", "psi_min"))
    return out


@functools.cache
def cube_converged(re: float) -> dict:
    """Our converged cube (``analysis.converged_cube``) at ``re``: ``{"u": (y, u)`` on
    x = z = 1/2, ``"v": (x, v)`` on y = z = 1/2 (every 1/32), ``"u_error", "v_error"``
    (Richardson estimates), ``"extrema": {name: (value, error)}``} for the names
    u_min, y_at_u_min, v_max, x_at_v_max, v_min, x_at_v_min."""
    if float(re) not in CUBE_CONVERGED_RES:
        raise ValueError(f"re must be one of {CUBE_CONVERGED_RES} for the converged cube, "
                         f"got re={re!r}")
    rows = [r for r in _rows("cube_converged.csv") if float(r["re"]) == float(re)]
    out = {"extrema": {}}
    for r in rows:
        if r["quantity"] not in ("u", "v"):
            out["extrema"][r["quantity"]] = (float(r["value"]), float(r["error"]))
    for comp in ("u", "v"):
        sel = [r for r in rows if r["quantity"] == comp]
        out[comp] = (np.array([float(r["position"]) for r in sel]),
                     np.array([float(r["value"]) for r in sel]))
        out[f"{comp}_error"] = np.array([float(r["error"]) for r in sel])
    return out


@functools.cache
def ghia(re: int) -> dict:
    """Ghia et al. 1982 at ``re``: ``{"u": (y, u), "v": (x, v)}`` numpy arrays, sorted."""
    if int(re) not in GHIA_RES:
        raise ValueError(f"re must be one of {GHIA_RES} for Ghia's tables, got re={re!r}")
    col = f"Re{int(re)}"
    out = {}
    for comp, fname, pos in (("u", "ghia1982_u_vertical_centreline.csv", "y"),
                             ("v", "ghia1982_v_horizontal_centreline.csv", "x")):
        rows = _rows(fname)
        s = np.array([float(r[pos]) for r in rows])
        val = np.array([float(r[col]) for r in rows])
        if comp == "u":
            for i, si in enumerate(s):
                if (int(re), round(si, 4)) in _MISPRINTS:
                    val[i] = np.nan
        order = np.argsort(s)
        out[comp] = (s[order], val[order])
    return out


@functools.cache
def botella_peyret(re: int = 1000) -> dict:
    """Botella & Peyret 1998 at Re = 1000: ``{"u": (y, u), "v": (x, v)}``."""
    if int(re) != 1000:
        raise ValueError(f"re must be 1000 for Botella & Peyret, got re={re!r}")
    u = _rows("botella_peyret1998_re1000_u.csv")
    v = _rows("botella_peyret1998_re1000_v.csv")
    return {"u": (np.array([float(r["y"]) for r in u]), np.array([float(r["u"]) for r in u])),
            "v": (np.array([float(r["x"]) for r in v]), np.array([float(r["v"]) for r in v]))}


@functools.cache
def dam_break_front() -> tuple:
    """Koshizuka & Oka 1996's experimental surge front: ``(T, Z)`` arrays, Z = x_front / L
    against T = t sqrt(2 g / L) (column width L, height 2L, tank 4L)."""
    rows = _rows("dam_break_koshizuka_oka1996_front.csv")
    return (np.array([float(r["T"]) for r in rows]), np.array([float(r["Z"]) for r in rows]))


def vortex_centres() -> list[dict]:
    """Rows of ``primary_vortex_centres.csv`` (re, psi_min, xc, yc, source)."""
    out = []
    for r in _rows("primary_vortex_centres.csv"):
        out.append({"re": float(r["re"]), "psi_min": float(r["psi_min"]),
                    "xc": float(r["xc"]) if r["xc"] else np.nan,
                    "yc": float(r["yc"]) if r["yc"] else np.nan, "source": r["source"]})
    return out


def seed_vortex_centres(re: float | None = None) -> list[dict]:
    """Rows of the thesis's Tables 1-9 (``seed_vortex_centres.csv``): table, re,
    source, xc, yc; the thesis's own row has source "thesis (seed, SPH 40x40)"."""
    rows = [{"table": int(r["seed_table"]), "re": float(r["re"]), "source": r["source"],
             "xc": float(r["xc"]), "yc": float(r["yc"])} for r in _rows("seed_vortex_centres.csv")]
    return rows if re is None else [r for r in rows if r["re"] == float(re)]


def seed_centrelines(re: float | None = None) -> list[dict]:
    """The thesis's Tables 10-21 (``seed_centrelines.csv``), one dict per table.

    Keys: ``table``, ``re``, ``component`` ("u" on x = 0.5 or "v" on y = 0.5),
    ``reference`` (its name), and numpy arrays ``position`` (y for u, x for v),
    ``reference_value``, ``thesis_value``, ``thesis_abs_deviation``, in table order.
    """
    tables: dict[int, dict] = {}
    for r in _rows("seed_centrelines.csv"):
        t = tables.setdefault(int(r["seed_table"]), {
            "table": int(r["seed_table"]), "re": float(r["re"]), "component": r["component"],
            "line": r["line"], "reference": r["reference"], "rows": []})
        t["rows"].append([float(r[k]) for k in ("position", "reference_value", "thesis_value",
                                                "thesis_abs_deviation")])
    out = []
    for t in sorted(tables.values(), key=lambda t: t["table"]):
        a = np.array(t.pop("rows"))
        t.update(position=a[:, 0], reference_value=a[:, 1], thesis_value=a[:, 2],
                 thesis_abs_deviation=a[:, 3])
        out.append(t)
    return out if re is None else [t for t in out if t["re"] == float(re)]


def reference_profiles(re: float) -> dict:
    """All centreline references available at ``re``: name -> {"u": ..., "v": ...};
    the converged one (at Ghia's stations) first where it exists."""
    out = {}
    if converged_res(re) is not None:
        out["converged"] = converged(re)
    if float(re) in GHIA_RES:
        out["ghia"] = ghia(int(re))
    if float(re) == 1000:
        out["botella"] = botella_peyret(1000)
    return out
