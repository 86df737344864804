"""Writing results: final state (npz), centrelines (csv), ParaView series (VTK via meshio).

The VTK series is one ``.vtu`` file per frame (points with a vertex cell each and
point data ``velocity``, ``density``, ``pressure``, ``kind``) written by meshio,
plus a ``.pvd`` collection that ParaView opens as a time series.
"""

from __future__ import annotations

import json
import os
from xml.sax.saxutils import quoteattr

import numpy as np

__all__ = ["save_final_state", "write_centrelines_csv", "write_vtk_series",
           "write_vtk_frames", "write_pvd", "write_json"]


def save_final_state(path, state, **scalars):
    """``npz`` with arrays x (N, d), v, rho, p, m, kind, t, step, status and the given
    scalars (e.g. h, dx, length, lid_velocity, re)."""
    np.savez(path, x=np.asarray(state.x), v=np.asarray(state.v), rho=np.asarray(state.rho),
             p=np.asarray(state.p), m=np.asarray(state.m), kind=np.asarray(state.kind),
             t=np.asarray(state.t), step=np.asarray(state.step),
             status=np.asarray(state.status), **{k: float(v) for k, v in scalars.items()})


def write_centrelines_csv(path, analysis):
    """Fine centrelines u(y) at x = 0.5 and v(x) at y = 0.5 (nondimensional); the header
    names the sampling (``analysis["sampling_order"]``: 0 Shepard's kernel average, 1 or 2
    the moving-least-squares fit of that degree, ``interpolation.sample_velocity``)."""
    f = analysis["fine"]
    order = analysis.get("sampling_order")
    how = ("sampling unrecorded" if order is None else "Shepard kernel average" if order == 0
           else f"moving-least-squares fit of degree {order}")
    with open(path, "w") as fh:
        fh.write(f"# u(y) on x=0.5 and v(x) on y=0.5, SPH velocities by {how}, "
                 "time-averaged; s is y for u and x for v\n")
        fh.write("s,u,v\n")
        for s, u, v in zip(f["s"], f["u"], f["v"]):
            fh.write(f"{s:.6f},{u:.8f},{v:.8f}\n")


def write_vtk_series(directory, frames, *, name="frame"):
    """Write ``frames`` (states) as ``directory/name_XXXXX.vtu`` + ``directory/name.pvd``."""
    entries = write_vtk_frames(directory, frames, name=name)
    return write_pvd(directory, entries, name=name)


def write_vtk_frames(directory, frames, *, first=0, name="frame"):
    """One ``.vtu`` per frame, numbered from ``first``; returns ``[(t, file name)]``."""
    import meshio

    os.makedirs(directory, exist_ok=True)
    entries = []
    for k, s in enumerate(frames, start=first):
        x = np.asarray(s.x, dtype=np.float64)
        pts = np.zeros((len(x), 3))
        pts[:, : x.shape[1]] = x
        vel = np.zeros((len(x), 3))
        vel[:, : x.shape[1]] = np.asarray(s.v)
        mesh = meshio.Mesh(
            pts, [("vertex", np.arange(len(x)).reshape(-1, 1))],
            point_data={"velocity": vel, "density": np.asarray(s.rho, np.float64),
                        "pressure": np.asarray(s.p, np.float64),
                        "kind": np.asarray(s.kind, np.int32)},
        )
        fname = f"{name}_{k:05d}.vtu"
        meshio.write(os.path.join(directory, fname), mesh)
        entries.append((float(s.t), fname))
    return entries


def write_pvd(directory, entries, *, name="frame"):
    """The ``.pvd`` collection listing ``entries`` ``[(t, file name)]``, written whole."""
    path = os.path.join(directory, f"{name}.pvd")
    with open(path + ".tmp", "w") as fh:
        fh.write('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n'
                 "  <Collection>\n")
        for t, fname in entries:
            fh.write(f'    <DataSet timestep="{t:.9g}" part="0" file={quoteattr(fname)}/>\n')
        fh.write("  </Collection>\n</VTKFile>\n")
    os.replace(path + ".tmp", path)
    return path


def write_json(path, obj):
    with open(path, "w") as fh:
        json.dump(obj, fh, indent=2, default=_default)


def jsonable(obj):
    """``obj`` with numpy scalars and arrays as Python numbers and lists (what ``write_json``
    writes), e.g. to send it to other processes."""
    return json.loads(json.dumps(obj, default=_default))


def _default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o)}")
