"""Published cavity benchmark data shipped with the package (``sph_jax/data/``).

Sources (first line of each CSV): Ghia, Ghia & Shin 1982 JCP 48:387 Tables I-II;
Botella & Peyret 1998 Comput. Fluids 27:421; primary vortex centres; the seed
thesis's Tables 1-21. Two misprints in Ghia's Table I are masked (NaN):
Re = 3200, y = 0.4531 (printed -0.86636) and Re = 10000, y = 0.5 (printed +0.03111).
"""

from __future__ import annotations

import csv
import functools
from importlib import resources

import numpy as np

__all__ = ["ghia", "botella_peyret", "vortex_centres", "seed_vortex_centres", "seed_centrelines",
           "reference_profiles", "GHIA_RES", "SEED_RES"]

GHIA_RES = (100, 1000, 3200, 5000, 7500, 10000)
SEED_RES = (0.0, 0.01, 0.1, 1.0, 10.0, 25.0, 40.0, 50.0, 100.0)  # thesis Tables 1-9
_MISPRINTS = {(3200, 0.4531), (10000, 0.5)}


def _rows(name):
    text = resources.files("sph_jax.data").joinpath(name).read_text()
    lines = [ln for ln in text.splitlines() if ln and not ln.startswith("#")]
    return list(csv.DictReader(lines))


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
    """All centreline references available at ``re``: name -> {"u": ..., "v": ...}."""
    out = {}
    if float(re) in GHIA_RES:
        out["ghia"] = ghia(int(re))
    if float(re) == 1000:
        out["botella"] = botella_peyret(1000)
    return out
