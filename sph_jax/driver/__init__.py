"""The driver layer: the one host loop around the pure rollouts (``loop.drive``).

``run`` (one rollout) and ``run_sweep`` (a batch) advance in chunks with a progress bar,
grow the buffers and rerun a chunk on overflow, stop a member on blow-up (step and cause)
or at steady state, and hand frames and energies to a sink as they come
(``output.RunDirectory`` streams them to disk).
"""

from .loop import CtrlC, RunInterrupted
from .output import ChunkReport, MemberSinks, NullSink, RunDirectory, read_frames
from .runs import RunResult, SimulationError, SweepResult, run, run_sweep

__all__ = ["run", "RunResult", "run_sweep", "SweepResult", "SimulationError", "RunInterrupted",
           "CtrlC", "ChunkReport", "NullSink", "MemberSinks", "RunDirectory", "read_frames"]
