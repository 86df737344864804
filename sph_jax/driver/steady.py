"""The steady-state test of the host loop: two consecutive time windows whose means agree.

SPH flows do not settle to a fixed point: particle noise keeps every observable fluctuating
(at Re = 1000, nx = 50, the cavity's kinetic energy by about 1 % from frame to frame and
the mean over 5 L/U by 0.9 %), so "steady" must be a statement about time averages.
``SteadyTest`` compares the means over the last two windows of ``window`` seconds,
A = (t - 2W, t - W] and B = (t - W, t], of every record (one per saved frame):

* the kinetic energy: |<E>_B - <E>_A| / <E>_B <= ``energy_rtol``;
* a monitored profile (e.g. the centreline velocities, in units of U):
  max |<f>_B - <f>_A| <= ``profile_atol``.

An exponential approach exp(-t / tau) changes the window mean by about (1 - exp(-W/tau)) of
what is left, so with W of the order of tau a passed test leaves a drift of the order of the
tolerance; noise adds about sqrt(2) times the standard error of a window mean. The jobs
choose W from the case's own spin-up time scale (``jobs.cavity``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["SteadyTest", "Verdict", "energy_rate"]


@dataclasses.dataclass(frozen=True)
class Verdict:
    """The test at time ``t``: ``passed``, the windows' relative kinetic-energy change and
    largest profile change (``None`` without a monitor), and the window [s]."""

    passed: bool
    t: float
    window: float
    energy_change: float
    profile_change: float | None

    def message(self) -> str:
        prof = "" if self.profile_change is None else \
            f", profiles by {self.profile_change:.2g} (max)"
        return (f"steady state at t = {self.t:.6g}: over two windows of {self.window:.4g} the "
                f"mean kinetic energy changed by {100 * self.energy_change:.2g} %{prof}")


@dataclasses.dataclass(frozen=True)
class SteadyTest:
    """Steady when the means over the last two windows agree (module docstring).

    window: W [s]; energy_rtol: on the relative kinetic-energy change; profile_atol: on the
    largest change of the monitored profile (``None``: not tested); t_min: no stop before
    this time [s]; min_records: records each window must hold.
    """

    window: float
    energy_rtol: float
    profile_atol: float | None = None
    t_min: float = 0.0
    min_records: int = 3

    def __post_init__(self):
        if not (np.isfinite(self.window) and self.window > 0):
            raise ValueError(f"window must be > 0, got window={self.window!r}")
        if not (np.isfinite(self.energy_rtol) and self.energy_rtol > 0):
            raise ValueError(f"energy_rtol must be > 0, got energy_rtol={self.energy_rtol!r}")
        if self.profile_atol is not None and not self.profile_atol > 0:
            raise ValueError(f"profile_atol must be > 0 or None, got "
                             f"profile_atol={self.profile_atol!r}")

    def check(self, times, energies, profiles=None, *, t_start: float = 0.0) -> Verdict | None:
        """The verdict after the last record, or ``None`` while the windows are not full.

        ``times``, ``energies``: per record; ``profiles``: per record, 1-D arrays (or
        ``None``); ``t_start``: when the run began (a window must not reach before it).
        """
        t = np.asarray(times, float)
        if len(t) == 0:
            return None
        now, w = t[-1], self.window
        if now - 2 * w < t_start - 1e-9 * max(1.0, abs(now)):
            return None
        a = (t > now - 2 * w) & (t <= now - w)
        b = t > now - w
        if a.sum() < self.min_records or b.sum() < self.min_records:
            return None
        e = np.asarray(energies, float)
        ea, eb = e[a].mean(), e[b].mean()
        if not eb > 0:
            return None
        de = abs(eb - ea) / eb
        dp = None
        if self.profile_atol is not None and profiles is not None:
            p = np.asarray(profiles, float)
            dp = float(np.max(np.abs(p[b].mean(0) - p[a].mean(0))))
        passed = (de <= self.energy_rtol and now >= self.t_min
                  and (dp is None or dp <= self.profile_atol))
        return Verdict(passed=bool(passed), t=float(now), window=w, energy_change=float(de),
                       profile_change=dp)


def energy_rate(times, energies, w):
    """|mean E over the last w records - mean over the w before| / (mean E * elapsed time).

    The rate the 0.1 driver tested (``run(steady_tol=...)`` with chunk records); kept as a
    diagnostic of a finished run.
    """
    if len(energies) < 2 * w:
        return None
    new, old = np.mean(energies[-w:]), np.mean(energies[-2 * w:-w])
    span = np.mean(times[-w:]) - np.mean(times[-2 * w:-w])
    if not new > 0 or not span > 0:
        return None
    return float(abs(new - old) / (new * span))
