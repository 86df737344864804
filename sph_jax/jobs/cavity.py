"""The lid-driven cavity, run properly at any Reynolds number: the one place for its run rules.

``sph-jax cavity``, ``sph-jax sweep``, ``sph-jax report``, ``sph-jax bench``, ``sph-jax stress``,
the examples and the notebooks all take their rules from here, so that the same case gives
the same answer everywhere.

Rules (``CavityJob.plan``; the case itself is ``cases.cavity.setup``):

* Re = 0 (Stokes flow) runs at Re = 1e-3 (``STOKES_RE``): inertia is 1e-3 of the viscous
  force, far below the discretisation error; Stokes symmetry puts the vortex centre at 0.5.
  The thesis scheme runs it at Re = 0.1 (``THESIS_STOKES_RE``, ``stokes_re``): its sound
  speed is set by the viscosity (c0 = 10 nu / L below Re = 1, ``cases.cavity``), and its
  lattice creeps at ~5e-4 nu / L whatever the lid speed (nx = 40: kinetic energy
  1.1e-4 (nu/L)^2 per unit mass after 0.3 L^2/nu with the lid at rest), 0.5 % of U at
  Re = 0.1 but 50 % at Re = 1e-3, where the vortex centre went to (0.37, 0.79). At Re = 0.1
  inertia moves the centre by ~0.0017 Re = 2e-4 (converged finite differences), below
  the scheme's error.
* Time unit T = min(L/U, L^2/nu) = (L/U) min(1, Re): the advective time, or below Re = 1 the
  diffusion time. The slowest Stokes mode of the square decays as exp(-52.3 nu t / L^2) (the
  clamped-plate buckling eigenvalue 5.30 pi^2), so Stokes flow is steady to 1e-4 after
  0.18 L^2/nu. ``--t-end`` and ``--t-min`` are in units of T.
* Steady state (``driver.steady.SteadyTest``): the means over two consecutive windows of W
  agree, the kinetic energy's to ``ENERGY_RTOL`` = 0.25 % and the centreline profiles'
  (u on x = L/2 and v on y = L/2 at 101 points each, in units of U) to ``PROFILE_ATOL`` =
  0.005 U at every point, both loosened by 50 / nx below nx = 50 (``tolerances``).
  W = sqrt(Re) L/U (at least 1 L/U; 0.1 L^2/nu below Re = 1, where the slowest Stokes mode
  decays in 0.019 L^2/nu), the spin-up time of the primary vortex, whose core is fed through
  boundary layers of thickness L Re^(-1/2): the kinetic energy is within 1 % of its plateau
  after 10, 22 and 31 L/U at Re = 100, 400 and 1000 (nx = 50). A fixed change per window
  of that length is a rate tolerance that tightens as Re^(-1/2).
  Why windows that long: particle noise keeps an SPH flow fluctuating about its steady state,
  slowly too. At nx = 50 the mean kinetic energy over 10 L/U wanders by 0.16 % (Re = 100),
  0.75 % (400) and 0.74 % (1000), so shorter windows pass by chance: at Re = 1000 a test
  with W = 5 L/U stopped at t = 44 with a mean kinetic energy 1.8 % from that of a run
  twice as long, and the old test (3-chunk windows, 1 % per L/U) stopped Re = 400 at 19 L/U
  while the energy was still rising by 1 % per L/U. Over pairs of runs (t, 2 t) from long
  runs, averages over 2 W agreed to 0.5 % in kinetic energy and 0.005 U in the profiles in
  69 % and 94 % of the pairs at Re = 400 with W = 10 L/U, and 100 % with W = 15.
  Why 50 / nx: the discretisation error falls as 1 / nx (u RMS against Ghia 0.0097, 0.0059,
  0.0043 at nx = 30, 50, 80, Re = 100), and so does the noise (the 5 L/U window's profile
  change 0.0096 at nx = 16, 0.0045 at nx = 50): a coarse run is not held to a time
  convergence finer than its spatial error. Above nx = 50 the tolerances stay put, as the
  noise falls more slowly than 1 / nx (x2.1 from nx = 16 to 50).
* Run length (``run_times``): no stop before t_min = min(10, max(3, Re / 2)) T (the floor of
  3 L/U: at Re = 1, nx = 50, the kinetic energy was steady by t = 0.9 but the vortex centre
  still moved, x_c = 0.482 there and 0.497 over t = 1.5-3); the run gives up at
  t_end = t_min + 8 W (90 L/U at Re = 100, 263 at Re = 1000) and says it is not steady.
  Below Re = 1: t_min = 0.4 T, t_end = 0.6 T (Stokes flow is steady to 1e-7 by 0.3 T).
  Chunks are min(1, t_end / 20) T, frames every tenth of a chunk.
* Results (profiles, vortex centre, psi_min, mean kinetic energy) are averaged over the two
  windows the steady test compared, the last 2 W of the run (at most half of it).
* Per-regime options of the modern scheme (``regime_options``): no transport velocity below
  Re = 1 (its background pressure rho0 c0^2 with the viscous-limited c0 only adds error there).
* Precision (``CavitySettings.precision``): float32 for the modern scheme (as on
  accelerators) where it holds the flow's density variations, float64 where it does not and
  for the thesis scheme (its SI units). The pressure is c0^2 (rho - rho0), and the flow needs
  density variations of max(U^2, nu U / L) / c0^2; float32 holds rho to 6e-8, so below a
  variation of ``FLOAT32_DENSITY_FLOOR`` = 1e-3 (Re <= 1 with the sound-speed rule: 1e-6 at
  Re = 0.01, where c0 = 1e4 U at nx = 50) the job runs in float64. Measured at Re = 0.01:
  float32 put the vortex centre at x_c = 0.5068 (nx = 30) and 0.5720 (nx = 50), float64 at
  0.49999 and 0.50013 (Stokes symmetry: 0.5). A float32 job in a process with x64 enabled
  runs on float32 copies of the set-up, so a job gives the same numbers in every process.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from ..analysis import io, plotting
from ..analysis.cavity import analyse_cavity
from ..analysis.interpolation import sampler
from ..cases import cavity
from ..driver import distributed
from ..driver.steady import SteadyTest
from .base import Job, Plan, build_in, execute, register, write_state_and_energy
from .sweep import run_jobs

__all__ = ["CavityJob", "CavitySettings", "STOKES_RE", "THESIS_STOKES_RE", "stokes_re",
           "run_reynolds", "run_times", "steady_window",
           "tolerances", "ENERGY_RTOL", "PROFILE_ATOL", "FLOAT32_DENSITY_FLOOR", "regime_options",
           "time_unit", "per_side", "run", "sweep", "sweep_table"]

STOKES_RE = 1e-3
THESIS_STOKES_RE = 0.1
DTYPES = ("float32", "float64")


FLOAT32_DENSITY_FLOOR = 1e-3
ENERGY_RTOL = 0.0025
PROFILE_ATOL = 0.005
PROFILE_POINTS = 101


def stokes_re(scheme: str) -> float:
    """The Reynolds number a Re = 0 (Stokes flow) case of ``scheme`` runs at."""
    return THESIS_STOKES_RE if scheme == "thesis" else STOKES_RE


def run_reynolds(re: float, scheme: str) -> float:
    """The Reynolds number a case at ``re`` runs at: ``stokes_re(scheme)`` for Re = 0, at
    least ``STOKES_RE`` otherwise."""
    return max(float(re), STOKES_RE) if re > 0 else stokes_re(scheme)


def steady_window(re: float) -> float:
    """W in units of T: sqrt(Re) L/U (at least 1), 0.1 L^2/nu below Re = 1."""
    return 0.1 if re < 1 else max(1.0, float(np.sqrt(re)))


def tolerances(nx: int) -> tuple[float, float]:
    """(energy_rtol, profile_atol) of the steady test at ``nx`` particles per side."""
    f = max(1.0, 50.0 / nx)
    return ENERGY_RTOL * f, PROFILE_ATOL * f


def run_times(re: float) -> tuple[float, float]:
    """(t_end, t_min) in units of T (module docstring)."""
    if re < 1:
        return 0.6, 0.4
    t_min = min(10.0, max(3.0, 0.5 * re))
    return t_min + 8.0 * steady_window(re), t_min


def regime_options(re: float, scheme: str) -> dict:
    """Scene options of ``scheme`` at ``re`` (run Re): the modern scheme drops the transport
    velocity below Re = 1.

    The transport-velocity formulation (Adami et al. 2013) keeps particles ordered under
    advection. Below Re = 1 the flow is steady (0.3 L^2 / nu) before a particle has travelled
    0.3 Re L, so the lattice stays ordered without it, and its background pressure
    p_b = rho0 c0^2, with the viscous-limited c0 ~ 2 nu / h, only adds error. Measured at
    nx = 30, Re = 0.01: psi_min -0.109 with it, -0.0997 without (Stokes: -0.1000); nx = 50,
    Re = 0.1: x_c 0.482 with it, 0.495 without (Stokes symmetry: 0.5). At Re = 1 it is still
    needed: without it fluid crossed the lid surface at t = 0.8 L/U (nx = 30).
    """
    return {"transport_velocity": False} if scheme == "modern" and re < 1 else {}


def per_side(scene) -> int:
    """Fluid particles per side of the square (or cube): n_fluid^(1/dim)."""
    return int(round(scene.n_fluid ** (1.0 / scene.dim)))


def time_unit(re: float, length: float = 1.0, lid_velocity: float = 1.0) -> float:
    """T = min(L/U, L^2/nu) = (L/U) min(1, Re) [s]."""
    return length / lid_velocity * min(1.0, re)


@dataclasses.dataclass(frozen=True)
class CavitySettings:
    """What defines a cavity run (all plain values: ``run.json`` stores them).

    re: Reynolds number (0: Stokes flow, run at ``stokes_re(scheme)``); nx: particles per side
    (None: 50 modern, 40 thesis); scheme: "modern" or "thesis"; dtype: "float32" or
    "float64" (None: float32 modern, float64 thesis, whose SI units need it); t_end, t_min: run
    length and earliest steady stop in units of T (None: ``run_times``); window: the steady
    test's window in T (None: ``steady_window``); energy_rtol, profile_atol: its
    tolerances (None: ``tolerances(nx)``); average_time: averaging window in T (None: the
    test's two windows); options: ``cases.cavity.setup`` options (kernel, h_factor,
    c0_factor, any Scene field), over the regime's.
    """

    re: float = 100.0
    nx: int | None = None
    scheme: str = "modern"
    dtype: str | None = None
    t_end: float | None = None
    t_min: float | None = None
    window: float | None = None
    energy_rtol: float | None = None
    profile_atol: float | None = None
    average_time: float | None = None
    options: dict = dataclasses.field(default_factory=dict)
    dim: ClassVar[int] = 2  # the geometry's dimension (the cube's settings: 3)

    def __post_init__(self):
        if not (isinstance(self.re, (int, float)) and np.isfinite(self.re) and self.re >= 0):
            raise ValueError(f"re must be a finite number >= 0 (0 for Stokes flow), "
                             f"got re={self.re!r}")
        if self.nx is not None and not (isinstance(self.nx, int) and self.nx >= 4):
            raise ValueError(f"nx must be an integer >= 4 (particles per side), got "
                             f"nx={self.nx!r}")
        if self.dtype not in DTYPES + (None,):
            raise ValueError(f"dtype must be one of {list(DTYPES)} or None (the scheme's), got "
                             f"dtype={self.dtype!r}")
        for name in ("t_end", "t_min", "window", "average_time", "energy_rtol",
                     "profile_atol"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a number > 0, got {name}={v!r}")

    @property
    def run_re(self) -> float:
        return run_reynolds(self.re, self.scheme)

    @property
    def precision(self) -> str:
        """The dtype the job runs in: ``dtype``, else float64 for the thesis scheme (its SI
        units) and wherever float32 cannot hold the density variations of the flow
        (``density_variation`` below ``FLOAT32_DENSITY_FLOOR``), else float32."""
        if self.dtype is not None:
            return self.dtype
        if self.scheme == "thesis":
            return "float64"
        return "float64" if self.density_variation < FLOAT32_DENSITY_FLOOR else "float32"

    @property
    def density_variation(self) -> float:
        """The relative density variation the flow needs, max(U^2, nu U / L) / c0^2: the
        pressure variations of inertia and of viscosity over rho0 c0^2 (modern scheme)."""
        nx = 50 if self.nx is None else self.nx
        c0 = self.options.get("c0_factor") or cavity.sound_speed_factor(
            self.run_re, nx,
            h_factor=cavity.modern_kernel(self.dim, self.options.get("kernel"),
                                          self.options.get("h_factor"))[1])
        return max(1.0, 1.0 / self.run_re) / c0**2


@register
class CavityJob(Job):
    """The lid-driven cavity to steady state (module docstring for the rules)."""

    name = "cavity"
    Settings = CavitySettings
    outputs = ("final_state.npz", "centrelines.csv", "centrelines.png", "flow.png",
               "kinetic_energy.png")
    geometry: dict = {}  # cases.cavity.setup options that make the case (the cube's dim = 3)
    default_nx: int | None = None  # None: the scheme's (cases.cavity.setup)

    def build(self):
        s = self.settings
        options = {**regime_options(s.run_re, s.scheme), **s.options, **self.geometry}
        nx = self.default_nx if s.nx is None else s.nx
        return build_in(s.precision, cavity.setup, re=s.run_re, nx=nx, scheme=s.scheme,
                        **options)

    def plan(self, scene, params) -> Plan:
        s = self.settings
        length, lid = float(scene.fluid_hi[0]), float(params.lid_velocity)
        t_unit = time_unit(s.run_re, length, lid)
        t_end_d, t_min_d = run_times(s.run_re)
        t_end = t_end_d if s.t_end is None else s.t_end
        t_min = t_min_d if s.t_min is None else s.t_min
        dt = float(params.dt)
        # chunks of one T, or t_end / 20 for short runs; frames every tenth of a chunk
        chunk = max(10, int(round(min(1.0, t_end / 20) * t_unit / dt / 10)) * 10)
        window = (steady_window(s.run_re) if s.window is None else s.window) * t_unit
        tol_e, tol_u = tolerances(per_side(scene))
        test = SteadyTest(window=window,
                          energy_rtol=tol_e if s.energy_rtol is None else s.energy_rtol,
                          profile_atol=tol_u if s.profile_atol is None else s.profile_atol,
                          t_min=t_min * t_unit)
        average = 2 * window if s.average_time is None else s.average_time * t_unit
        return Plan(time_unit=t_unit, t_end=t_end * t_unit, t_min=t_min * t_unit,
                    chunk_steps=chunk, save_every=chunk // 10, steady=test, average=average,
                    unit_name="L/U" if s.run_re >= 1 else "L^2/nu")

    def monitor(self, scene, params):
        """u(y) on x = L/2 and v(x) on y = L/2 at ``PROFILE_POINTS`` each, in units of U (the
        cube's on its mid-plane z = L/2)."""
        length, lid = float(scene.fluid_hi[0]), float(params.lid_velocity)
        s = np.linspace(0.0, length, PROFILE_POINTS)
        half = np.full_like(s, 0.5 * length)
        mid = [half] * (scene.dim - 2)
        pts = np.concatenate([np.stack([half, s, *mid], 1), np.stack([s, half, *mid], 1)])
        f = sampler(scene)

        def watch(states):
            v = [np.asarray(f(st, params, pts.astype(np.asarray(st.x).dtype))) for st in states]
            return np.stack([np.concatenate([w[:PROFILE_POINTS, 0], w[PROFILE_POINTS:, 1]])
                             for w in v]) / lid

        return watch

    def describe(self, scene, params) -> str:
        s = self.settings
        nx = per_side(scene)
        return (f"{self.name} Re = {s.re:g}, nx = {nx}, scheme {s.scheme}: {scene.n_fluid} fluid + "
                f"{scene.n_wall + scene.n_moving} wall particles, dt = {float(params.dt):.4g}, "
                f"kernel {scene.kernel}, h = {float(params.h):.4g}, c0 = {float(params.c0):.4g}")

    def header(self, scene, params, plan) -> dict:
        s = self.settings
        return {**super().header(scene, params, plan), "re": s.re, "run_re": s.run_re,
                "nx": per_side(scene), "scheme": s.scheme,
                "kernel": scene.kernel, "c0": float(params.c0)}

    def averaged_frames(self, result, plan) -> list:
        """The frames of the last min(average, t / 2) of the run (the final state if none)."""
        t_last = float(result.state.t)
        window = min(plan.average, 0.5 * t_last)
        return [f for f in result.frames if float(f.t) >= t_last - window] or [result.state]

    def analyse(self, result, scene, params, plan) -> dict:
        length, lid = float(scene.fluid_hi[0]), float(params.lid_velocity)
        frames = self.averaged_frames(result, plan)
        a = analyse_cavity(result.scene, frames, params, re=self.settings.re, length=length,
                           lid_velocity=lid)
        t = np.asarray(result.times)
        e = np.asarray(result.kinetic_energy)[t >= float(frames[0].t)]
        summary = {"averaged_frames": len(frames),
                   "average_time": (float(result.state.t) - float(frames[0].t)) / plan.time_unit,
                   "kinetic_energy_mean": float(e.mean()) if len(e) else None,
                   "kinetic_energy_std": float(e.std()) if len(e) else None,
                   "vortex_centre": list(a["vortex_centre"]), "psi_min": a["psi_min"],
                   "errors": a["errors"]}
        return {"summary": summary, "analysis": a}

    def write(self, out, result, analysis, scene, params, plan) -> None:
        length, lid = float(scene.fluid_hi[0]), float(params.lid_velocity)
        nx = per_side(scene)
        write_state_and_energy(out, result, plan, h=float(params.h), dx=length / nx,
                               length=length, lid_velocity=lid, re=self.settings.re)
        if analysis is None:
            return
        a = analysis["analysis"]
        io.write_centrelines_csv(out.file("centrelines.csv"), a)
        plotting.plot_centrelines(out.file("centrelines.png"), a, re=self.settings.re)
        plotting.plot_flow(out.file("flow.png"), a)

    def report(self, s: dict) -> None:
        _print_table(s)
        if s["status"] == "completed":
            c = s.get("steady_check")
            why = ("the run is shorter than the two windows the steady test compares" if c is None
                   else f"the last windows' kinetic energy changed by "
                   f"{100 * c['energy_change']:.2g} %, profiles by {c['profile_change']}")
            print(f"warning: not steady by t_end = {s['plan']['t_end']:g} {s['time_unit_name']}"
                  f" ({why}); the results may still change: rerun with a larger --t-end")


def _print_table(s):
    e = s["errors"]
    print(f"\n{'quantity':<28}{'value':>12}")
    print(f"{'-' * 40}")
    rows = [("vortex centre x", s["vortex_centre"][0]), ("vortex centre y", s["vortex_centre"][1]),
            ("psi_min", s["psi_min"])]
    rows += [(k, v) for k, v in e.items() if isinstance(v, float)]
    rows += [("mean kinetic energy", s["kinetic_energy_mean"]),
             ("steps", s["n_steps"]), ("t_end", s["t_end"]), ("compile s", s["compile_s"]),
             ("run s", s["run_s"]), ("steps/s", s["steps_per_s"]),
             ("particle-steps/s", s["particle_steps_per_s"])]
    for k, v in rows:
        print(f"{k:<28}{v:>12.5g}")


def run(out=None, *, force=False, vtk=False, progress=True, **settings) -> dict:
    """``CavityJob(**settings)`` executed into ``out`` (``jobs.base.execute``): the summary."""
    return execute(CavityJob(**settings), out, force=force, vtk=vtk, progress=progress)


def sweep(res, *, nx=40, out=None, scheme="modern", dtype=None, t_end=None, t_min=None,
          mode=None, force=False, progress=True, log=print, **options) -> dict:
    """The cavity at several Reynolds numbers in batched runs (``jobs.sweep.run_jobs``), each
    member by ``CavityJob``'s rules; writes the members' run directories ``re<Re>/``,
    ``sweep.json``, ``sweep_table.md`` and ``centrelines.png``. Returns the combined dict."""
    jobs = [CavityJob(re=float(re), nx=nx, scheme=scheme, dtype=dtype, t_end=t_end,
                      t_min=t_min, options=dict(options)) for re in res]
    names = [f"re{float(re):g}" for re in res]
    combined = run_jobs(jobs, out, names=names, mode=mode, force=force, progress=progress,
                        log=log)
    table = sweep_table(combined["members"])
    if out is not None and distributed.process_index() == 0:  # every member's, gathered
        with open(f"{out}/sweep_table.md", "w") as fh:
            fh.write(table)
        done = [(a, re) for a, re in zip(combined["analyses"], res) if a is not None]
        if done:
            plotting.plot_sweep_centrelines(f"{out}/centrelines.png", [a for a, _ in done],
                                            [re for _, re in done])
    log(table)
    for m in combined["members"]:
        if m.get("status") not in ("steady", "completed"):
            log(f"Re = {m['re']:g}: {m.get('status')}: {m.get('message', '')}")
    return combined


def sweep_table(members) -> str:
    """Markdown table of a cavity sweep's member summaries."""
    lines = ["| Re | c0 | dt | steps | t_end | status | x_c | y_c | psi_min | ghia u RMS | "
             "ghia v RMS | botella u RMS | botella v RMS |", "|" + "---|" * 13]
    for w in members:
        if "vortex_centre" not in w:
            lines.append(f"| {w.get('re', float('nan')):g} | - | - | {w.get('n_steps', '-')} | "
                         f"- | {w.get('status')} | - | - | - | - | - | - | - |")
            continue
        e = w["errors"]
        cells = [f"{e[k]:.4f}" if k in e else "-" for k in
                 ("ghia_u_rms", "ghia_v_rms", "botella_u_rms", "botella_v_rms")]
        lines.append(f"| {w['re']:g} | {w['c0']:.3g} | {w['dt']:.3g} | {w['n_steps']} | "
                     f"{w['t_end']:.4g} | {w['status']} | {w['vortex_centre'][0]:.4f} | "
                     f"{w['vortex_centre'][1]:.4f} | {w['psi_min']:.5f} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
