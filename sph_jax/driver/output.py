"""What the host loop hands on after every chunk, and the run directory that streams it to disk.

``ChunkReport``: one member's new frames, time, kinetic energy and state of the run after
a chunk. A sink is any object with ``on_chunk(report)``: ``NullSink`` drops them,
``RunDirectory`` writes them as they come, so that a crash or Ctrl-C keeps what was computed::

    DIR/run.json            what reproduces the run (written before it starts, by the job)
    DIR/summary.json        rewritten after every chunk ("partial": true, "status": "running"),
                            then the final summary ("partial": false) or the failure's
    DIR/energy.csv          t, kinetic energy: one line per saved frame
    DIR/frames/particles.npz, frames/chunk_NNNNN.npz
                            mass and kind once; each chunk's frames stacked (t, step, x, v,
                            rho, p), every file written whole (a temporary file, then renamed)
    DIR/vtk/frame_NNNNN.vtu, vtk/frame.pvd    with ``vtk=True``, the .pvd rewritten each chunk

A run directory belongs to one run. ``RunDirectory.prepare`` refuses a directory that holds
anything unless ``force``; with ``force`` it removes the files an earlier run recorded in its
``run.json`` (and the known outputs), never anything else, so two runs' files never mix.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import shutil

import numpy as np

from ..analysis import io

__all__ = ["ChunkReport", "NullSink", "RunDirectory", "MemberSinks", "read_frames"]

STREAMED = ("run.json", "summary.json", "energy.csv", "frames", "vtk")


@dataclasses.dataclass
class ChunkReport:
    """After a chunk: ``member`` (index in the batch), its new ``frames`` (host states),
    the ``times`` [s] and kinetic ``energies`` [J] of its new records (one per frame), the
    time ``t`` [s] and ``n_steps`` reached, ``failed`` / ``steady`` and the run's
    ``message`` so far."""

    member: int
    frames: list
    times: list
    energies: list
    t: float
    n_steps: int
    failed: bool
    steady: bool
    message: str


class NullSink:
    """A sink that keeps nothing."""

    def on_chunk(self, report: ChunkReport) -> None:
        pass


class MemberSinks:
    """Dispatches each member's reports to its own sink (a sweep's run directories)."""

    def __init__(self, sinks):
        self.sinks = list(sinks)

    def on_chunk(self, report: ChunkReport) -> None:
        self.sinks[report.member].on_chunk(report)


def _atomic_write(path: pathlib.Path, write) -> None:
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    os.replace(tmp, path)


def _atomic_npz(path: pathlib.Path, **arrays) -> None:
    def write(tmp):
        with open(tmp, "wb") as fh:  # a file object: np.savez would append .npz to a path
            np.savez(fh, **arrays)

    _atomic_write(path, write)


class RunDirectory:
    """One run's output directory; also the sink that streams the run into it.

    Args:
      path: the directory (created).
      outputs: file names the job writes at the end (removed, with the streamed ones,
        when a later run takes the directory over with ``force``).
      summary: the static part of every partial summary (the job's settings).
      vtk: stream a ParaView series too.
      force: take over a directory that holds files (see the module docstring).
    """

    def __init__(self, path, *, outputs=(), summary=None, vtk=False, force=False):
        self.path = pathlib.Path(path)
        self.outputs = tuple(outputs)
        self.base = dict(summary or {})
        self.vtk = vtk
        self._chunks = 0
        self._vtk_entries = []
        self.prepare(force)

    def prepare(self, force: bool) -> None:
        """Refuse a non-empty directory, or (``force``) remove an earlier run's files."""
        p = self.path
        if p.exists() and not p.is_dir():
            raise ValueError(f"out must be a directory, got out={str(p)!r} (a file)")
        present = sorted(os.listdir(p)) if p.exists() else []
        if present and not force:
            raise FileExistsError(
                f"output directory {str(p)!r} is not empty ({len(present)} entries, e.g. "
                f"{present[0]!r}); choose another --out or pass --force to replace the earlier "
                "run's files")
        owned = set(STREAMED) | set(self.outputs)
        record = p / "run.json"
        if record.exists():
            try:
                owned |= set(json.loads(record.read_text()).get("outputs", []))
            except (OSError, ValueError):
                pass
        for name in present:
            if name in owned or name.endswith(".tmp"):
                target = p / name
                shutil.rmtree(target) if target.is_dir() else target.unlink()
        p.mkdir(parents=True, exist_ok=True)

    def file(self, name: str) -> str:
        return str(self.path / name)

    def write_json(self, name: str, obj) -> None:
        _atomic_write(self.path / name, lambda tmp: io.write_json(tmp, obj))

    def write_summary(self, summary: dict) -> None:
        """``summary.json``, written whole (the partial ones and the final one)."""
        self.write_json("summary.json", {**self.base, **summary})

    def on_chunk(self, report: ChunkReport) -> None:
        if report.frames:
            self._write_frames(report.frames)
        new = not (self.path / "energy.csv").exists()
        with open(self.path / "energy.csv", "a") as fh:
            if new:
                fh.write("t,kinetic_energy\n")
            fh.writelines(f"{t:.9g},{e:.9g}\n" for t, e in zip(report.times, report.energies))
        # "running" until the job writes its final summary (analysis included)
        self.write_summary({"partial": True, "status": "running", "t_end": report.t,
                            "n_steps": report.n_steps, "steady": report.steady,
                            "failed": report.failed, "message": report.message})

    def _write_frames(self, frames) -> None:
        d = self.path / "frames"
        if self._chunks == 0:
            d.mkdir(exist_ok=True)
            f0 = frames[0]
            _atomic_npz(d / "particles.npz", m=np.asarray(f0.m), kind=np.asarray(f0.kind))
        stack = {k: np.stack([np.asarray(getattr(f, k)) for f in frames])
                 for k in ("t", "step", "x", "v", "rho", "p")}
        name = f"chunk_{self._chunks:05d}.npz"
        _atomic_npz(d / name, **stack)
        self._chunks += 1
        if self.vtk:
            first = len(self._vtk_entries)
            self._vtk_entries += io.write_vtk_frames(self.path / "vtk", frames, first=first)
            io.write_pvd(self.path / "vtk", self._vtk_entries)


def read_frames(path) -> dict:
    """The frames a ``RunDirectory`` streamed, stacked in time order.

    Returns ``{"t": (F,), "step": (F,), "x": (F, N, dim), "v", "rho", "p", "m": (N,),
    "kind": (N,)}`` (numpy); ``path`` is the run directory.
    """
    d = pathlib.Path(path) / "frames"
    chunks = sorted(d.glob("chunk_*.npz"))
    if not chunks:
        raise FileNotFoundError(f"no frames under {str(d)!r}")
    parts = [dict(np.load(c)) for c in chunks]
    out = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    out.update(dict(np.load(d / "particles.npz")))
    return out
