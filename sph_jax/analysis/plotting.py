"""Matplotlib figures of the runs (cavity, channel, vortex, dam break), written to files.

The figures are ``matplotlib.figure.Figure`` objects saved with the Agg renderer; pyplot is
never imported, so the package leaves the user's backend alone (a notebook's inline figures
stay on after ``import sph_jax``; ``matplotlib.use("Agg")`` at import had switched them off).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from . import references

__all__ = ["subplots", "plot_centrelines", "plot_flow", "plot_kinetic_energy",
           "plot_sweep_centrelines", "plot_decay", "plot_profile", "plot_front",
           "plot_energies", "plot_pressure_snapshot", "finish"]


def subplots(*args, **kwargs):
    """``(fig, axes)`` as pyplot's ``subplots`` returns them, on a figure outside pyplot (no
    backend, nothing to close: ``fig.savefig(path)`` renders it with Agg)."""
    figsize = kwargs.pop("figsize", None)
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(*args, **kwargs)


def plot_centrelines(path, analysis, *, re, label="sph_jax"):
    """u(y) on x = 0.5 and v(x) on y = 0.5 against the references available at ``re``."""
    f = analysis["fine"]
    fig, ax = subplots(1, 2, figsize=(10, 4.5))
    ax[0].plot(f["u"], f["s"], "k-", label=label)
    ax[1].plot(f["s"], f["v"], "k-", label=label)
    if references.converged_res(re) is not None:  # the truth first, the published tables beside
        c = references.converged(re, stations="all")
        ax[0].plot(c["u"][1], c["u"][0], "--", color="0.5", lw=1, label="converged solution")
        ax[1].plot(c["v"][0], c["v"][1], "--", color="0.5", lw=1, label="converged solution")
    markers = {"ghia": ("o", "Ghia et al. 1982"), "botella": ("s", "Botella & Peyret 1998")}
    for name, (mk, lab) in markers.items():
        if name in analysis:
            r = analysis[name]
            ax[0].plot(r["u_ref"], r["y"], mk, mfc="none", color="C0" if name == "ghia" else "C3",
                       label=lab)
            ax[1].plot(r["x"], r["v_ref"], mk, mfc="none", color="C0" if name == "ghia" else "C3",
                       label=lab)
    ax[0].set(xlabel="u / U", ylabel="y / L", title=f"u on x = 0.5, Re = {re:g}")
    ax[1].set(xlabel="x / L", ylabel="v / U", title=f"v on y = 0.5, Re = {re:g}")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def plot_flow(path, analysis, state=None, *, n_fluid=None, length=1.0, lid_velocity=1.0):
    """Speed and streamlines (from the interpolated grid), vortex centre marked."""
    g, u, v = analysis["grid"], analysis["ugrid"], analysis["vgrid"]
    speed = np.hypot(u, v)
    fig, ax = subplots(figsize=(6, 5.2))
    im = ax.pcolormesh(g, g, speed.T, shading="auto", cmap="viridis")
    ax.streamplot(g, g, u.T, v.T, color="w", density=1.4, linewidth=0.6, arrowsize=0.6)
    ax.contour(g, g, analysis["psi"].T, levels=12, colors="k", linewidths=0.4, alpha=0.5)
    xc, yc = analysis["vortex_centre"]
    ax.plot([xc], [yc], "r+", ms=12, mew=2, label=f"centre ({xc:.4f}, {yc:.4f})")
    ax.set(xlim=(0, 1), ylim=(0, 1), aspect="equal", xlabel="x / L", ylabel="y / L",
           title=f"|v| / U and streamlines, psi_min = {analysis['psi_min']:.5f}")
    fig.colorbar(im, ax=ax, label="|v| / U")
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def plot_kinetic_energy(path, times, energies, *, unit="L/U"):
    """Kinetic energy against time (convergence to steady state); ``times`` in ``unit``."""
    fig, ax = subplots(figsize=(6, 4))
    ax.plot(times, energies, "k.-", ms=3)
    ax.set(xlabel=f"t / ({unit})", ylabel="kinetic energy", title="convergence in time")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def plot_sweep_centrelines(path, analyses, res):
    """Centrelines of every member of a sweep in one figure (references as markers)."""
    fig, ax = subplots(1, 2, figsize=(11, 4.5))
    for k, (a, re) in enumerate(zip(analyses, res)):
        f = a["fine"]
        ax[0].plot(f["u"], f["s"], "-", color=f"C{k}", label=f"Re = {re:g}")
        ax[1].plot(f["s"], f["v"], "-", color=f"C{k}", label=f"Re = {re:g}")
        if "ghia" in a:
            g = a["ghia"]
            ax[0].plot(g["u_ref"], g["y"], "o", mfc="none", color=f"C{k}")
            ax[1].plot(g["x"], g["v_ref"], "o", mfc="none", color=f"C{k}")
    ax[0].set(xlabel="u / U", ylabel="y / L", title="u on x = 0.5 (o: Ghia 1982)")
    ax[1].set(xlabel="x / L", ylabel="v / U", title="v on y = 0.5")
    finish(fig, ax, path, fontsize=8)


def finish(fig, axes, path, *, dpi=120, fontsize=None):
    """Grid and legend on every axis, then save ``path`` and close the figure."""
    for a in axes:
        a.grid(alpha=0.3)
        a.legend(fontsize=fontsize)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)


def plot_decay(path, t, exact, measures, *, re):
    """Decay of a Taylor-Green vortex's amplitude against exp(-8 pi^2 t / Re)."""
    fig, ax = subplots(figsize=(6, 4))
    ax.semilogy(t, exact, "k-", label="exact exp(-8 pi^2 t / Re)")
    for (name, v), mk in zip(measures.items(), ("o", "s", "^")):
        ax.semilogy(t, v, mk, mfc="none", ms=4, label=name)
    ax.set(xlabel="t U / L", ylabel="amplitude / U", title=f"Taylor-Green, Re = {re:g}")
    finish(fig, [ax], path, fontsize=8)


def plot_profile(path, y, u, u_exact, *, t):
    """A channel's velocity profile (particles) against the exact one."""
    fig, ax = subplots(figsize=(5, 4))
    ax.plot(u, y, ".", ms=3, label="particles")
    ax.plot(u_exact, y, "k-", label="series solution")
    ax.set(xlabel="u", ylabel="y", title=f"Poiseuille at t = {t:.4g}")
    finish(fig, [ax], path)


def plot_front(path, T, Z, height=None, *, label="sph_jax"):
    """The dam break's surge front Z = x / L (and residual column height / L) against
    T = t sqrt(2 g / L), with Koshizuka & Oka 1996's experiment."""
    te, ze = references.dam_break_front()
    fig, ax = subplots(figsize=(6, 4.2))
    ax.plot(T, Z, "k-", label=f"front, {label}")
    ax.plot(te, ze, "o", mfc="none", color="C3", label="front, Koshizuka & Oka 1996")
    if height is not None:
        ax.plot(T, height, "--", color="C0", label=f"column height, {label}")
    ax.set(xlabel="T = t sqrt(2 g / L)", ylabel="Z = x / L  (height / L)",
           title="dam break: surge front")
    finish(fig, [ax], path, fontsize=8)


def plot_energies(path, T, kinetic, potential, *, scale):
    """Kinetic, potential and their sum against T, in units of ``scale`` (the initial
    potential energy); the sum falls only through dissipation."""
    k, p = np.asarray(kinetic) / scale, np.asarray(potential) / scale
    fig, ax = subplots(figsize=(6, 4.2))
    ax.plot(T, k, label="kinetic")
    ax.plot(T, p, label="potential")
    ax.plot(T, k + p, "k-", label="kinetic + potential")
    ax.set(xlabel="T = t sqrt(2 g / L)", ylabel="energy / initial potential energy",
           title="dam break: energy")
    finish(fig, [ax], path, fontsize=8)


def plot_pressure_snapshot(path, x, p, *, length, rho_g_h, T, walls=None):
    """Fluid particles coloured by pressure / (rho0 g H) at time T; walls in grey."""
    x = np.asarray(x) / length
    fig, ax = subplots(figsize=(8, 3.6))
    if walls is not None:
        w = np.asarray(walls) / length
        ax.scatter(w[:, 0], w[:, 1], s=1, c="0.6", lw=0)
    im = ax.scatter(x[:, 0], x[:, 1], s=2, c=np.asarray(p) / rho_g_h, cmap="viridis",
                    vmin=0.0, vmax=1.0, lw=0)
    top = max(2.2, float(x[:, 1].max()) + 0.2)  # the fluid, not the whole height of the walls
    ax.set(aspect="equal", ylim=(-0.2, top), xlabel="x / L", ylabel="y / L", title=f"T = {T:.2f}")
    fig.colorbar(im, ax=ax, label="p / (rho0 g H)", shrink=0.8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def plot_cube_centrelines(path, analysis, *, re):
    """The cube's mid-plane centrelines against our converged cube where tabulated
    (``references.cube_converged``); the square cavity's converged solution at the same Re
    beside, for comparison (the cube's side walls slow its mid-plane flow)."""
    f = analysis["fine"]
    fig, ax = subplots(1, 2, figsize=(10, 4.5))
    ax[0].plot(f["u"], f["s"], "k-", label="sph_jax, cube mid-plane z = L/2")
    ax[1].plot(f["s"], f["v"], "k-", label="sph_jax, cube mid-plane z = L/2")
    if float(re) in references.CUBE_CONVERGED_RES:
        c = references.cube_converged(re)
        ax[0].plot(c["u"][1], c["u"][0], "o", mfc="none", color="C3", ms=4,
                   label="converged cube (finite volumes)")
        ax[1].plot(c["v"][0], c["v"][1], "o", mfc="none", color="C3", ms=4,
                   label="converged cube (finite volumes)")
    if references.converged_res(re) is not None:
        c = references.converged(re, stations="all")
        ax[0].plot(c["u"][1], c["u"][0], ":", color="0.5", label="2-D square cavity (not the cube)")
        ax[1].plot(c["v"][0], c["v"][1], ":", color="0.5", label="2-D square cavity (not the cube)")
    ax[0].set(xlabel="u / U", ylabel="y / L", title=f"u on x = z = 0.5, Re = {re:g}")
    ax[1].set(xlabel="x / L", ylabel="v / U", title=f"v on y = z = 0.5, Re = {re:g}")
    finish(fig, ax, path, fontsize=8)


def plot_cube_convergence(path, curves, reference):
    """Mid-plane centrelines of several runs (``curves``: [(label, {"s", "u", "v"})]) against
    the converged cube (``references.cube_converged``)."""
    fig, ax = subplots(1, 2, figsize=(10, 4.5))
    for k, (label, f) in enumerate(curves):
        ax[0].plot(f["u"], f["s"], "-", color=f"C{k}", label=label)
        ax[1].plot(f["s"], f["v"], "-", color=f"C{k}", label=label)
    ax[0].plot(reference["u"][1], reference["u"][0], "ko", mfc="none", ms=4,
               label="converged cube (finite volumes)")
    ax[1].plot(reference["v"][0], reference["v"][1], "ko", mfc="none", ms=4,
               label="converged cube (finite volumes)")
    ax[0].set(xlabel="u / U", ylabel="y / L", title="cube, u on x = z = 0.5")
    ax[1].set(xlabel="x / L", ylabel="v / U", title="cube, v on y = z = 0.5")
    finish(fig, ax, path, fontsize=8)


def plot_cube_slice(path, analysis):
    """Speed and in-plane streamlines on the cube's mid-plane z = L/2."""
    g, u, v = analysis["grid"], analysis["ugrid"], analysis["vgrid"]
    fig, ax = subplots(figsize=(6, 5.2))
    im = ax.pcolormesh(g, g, np.hypot(u, v).T, shading="auto", cmap="viridis")
    ax.streamplot(g, g, u.T, v.T, color="w", density=1.2, linewidth=0.6, arrowsize=0.6)
    ax.set(xlim=(0, 1), ylim=(0, 1), aspect="equal", xlabel="x / L", ylabel="y / L",
           title="cube, mid-plane z = L/2: |(u, v)| / U")
    fig.colorbar(im, ax=ax, label="|(u, v)| / U")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
