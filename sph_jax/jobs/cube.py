"""The lid-driven cube, run properly: ``sph-jax cube``.

The case is ``cases.cavity.setup(dim=3)``: the modern scheme in the cube [0, L]^3, the lid
y = L moving along +x, walls of dummy particles on all six faces, nx^3 fluid particles.

Rules: the square cavity's (``jobs.cavity``; ``CubeJob`` is a ``CavityJob``): the time unit,
the run length, the steady test (on the kinetic energy and on the centreline profiles, here
those of the mid-plane z = L/2), the per-regime options and the averaging window. Results
(``analysis.cube``): the mid-plane centrelines u(y) on x = z = L/2 and v(x) on y = z = L/2
(``centrelines.csv``, ``centrelines.png``), their extrema, the departure from the mirror
symmetry about z = L/2, and the mid-plane slice (``slice.png``); ``--vtk`` writes the
ParaView series.

Errors are quoted against our converged cube (``analysis.converged_cube``: finite volumes
on 16^3 to 64^3 cells, Richardson-extrapolated), tabulated at Re = 100: the package holds no
published cube table (Ku, Hirsh & Taylor 1987 and Albensoeder & Kuhlmann 2005 could not be
retrieved here). The figure draws it, and the 2-D square cavity's converged solution for
comparison (the cube's side walls slow its mid-plane flow).
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from ..analysis import plotting
from ..analysis.converged_cube import EXTREMA
from ..analysis.cube import analyse_cube
from .base import execute, register, write_state_and_energy
from .cavity import CavityJob, CavitySettings, per_side

__all__ = ["CubeJob", "CubeSettings", "run"]


@dataclasses.dataclass(frozen=True)
class CubeSettings(CavitySettings):
    """The cavity's settings (``jobs.cavity.CavitySettings``) for the cube; nx: particles per
    side (None: 20); the modern scheme only (the thesis's virtual walls are 2-D)."""

    dim: ClassVar[int] = 3

    def __post_init__(self):
        super().__post_init__()
        if self.scheme != "modern":
            raise ValueError(f"scheme must be 'modern' for the cube (the thesis's walls are "
                             f"2-D), got scheme={self.scheme!r}")


@register
class CubeJob(CavityJob):
    """The lid-driven cube to steady state (module docstring)."""

    name = "cube"
    Settings = CubeSettings
    outputs = ("final_state.npz", "centrelines.csv", "centrelines.png", "slice.png",
               "kinetic_energy.png")
    geometry = {"dim": 3}
    default_nx = 20

    def analyse(self, result, scene, params, plan) -> dict:
        length, lid = float(scene.fluid_hi[0]), float(params.lid_velocity)
        frames = self.averaged_frames(result, plan)
        a = analyse_cube(result.scene, frames, params, re=self.settings.re, length=length,
                         lid_velocity=lid)
        keys = (*EXTREMA, "symmetry_error")
        summary = {"averaged_frames": len(frames),
                   "average_time": (float(result.state.t) - float(frames[0].t)) / plan.time_unit,
                   **{k: a[k] for k in keys},
                   "errors": {k: v for k, v in a["errors"].items()
                              if k.startswith("converged_")}}
        return {"summary": summary, "analysis": a}

    def write(self, out, result, analysis, scene, params, plan) -> None:
        length, lid = float(scene.fluid_hi[0]), float(params.lid_velocity)
        write_state_and_energy(out, result, plan, h=float(params.h), dx=length / per_side(scene),
                               length=length, lid_velocity=lid, re=self.settings.re)
        if analysis is None:
            return
        a = analysis["analysis"]
        f = a["fine"]
        np.savetxt(out.file("centrelines.csv"), np.stack([f["s"], f["u"], f["v"]], 1),
                   delimiter=",", header="s,u_on_x_z_half,v_on_y_z_half", comments="")
        plotting.plot_cube_centrelines(out.file("centrelines.png"), a, re=self.settings.re)
        plotting.plot_cube_slice(out.file("slice.png"), a)

    def report(self, s: dict) -> None:
        if "u_min" in s:
            print(f"mid-plane: u_min {s['u_min']:.4f} at y = {s['y_at_u_min']:.2f}, v_max "
                  f"{s['v_max']:.4f} at x = {s['x_at_v_max']:.2f}, v_min {s['v_min']:.4f} at "
                  f"x = {s['x_at_v_min']:.2f}; symmetry about z = L/2 to "
                  f"{s['symmetry_error']:.2g} U")
        e = s.get("errors", {})
        if e:
            print(f"against the converged cube: u RMS {e['converged_u_rms']:.4f} "
                  f"(max {e['converged_u_max']:.4f}), v RMS {e['converged_v_rms']:.4f} "
                  f"(max {e['converged_v_max']:.4f}); u_min {e['converged_u_min_diff']:+.4f}, "
                  f"v_max {e['converged_v_max_diff']:+.4f}, v_min {e['converged_v_min_diff']:+.4f}")
        else:
            print(f"no converged cube reference at Re = {self.settings.re:g} "
                  f"(tabulated: Re = 100)")
        if s["status"] == "completed":  # ran to t_end without passing the steady test
            print(f"warning: not steady by t_end = {s['plan']['t_end']:g} "
                  f"{s['time_unit_name']}: rerun with a larger --t-end")


def run(out=None, *, force=False, vtk=False, progress=True, **settings) -> dict:
    """``CubeJob(**settings)`` executed into ``out``: the summary."""
    return execute(CubeJob(**settings), out, force=force, vtk=vtk, progress=progress)
