"""
Chunks of a batch: what an engine sends to a worker and what comes back.

A worker gets a slice of the batch, small whatever its number of runs: for Monte Carlo
(:class:`~synchro_ros.studies.batch_runs.MonteCarloSlice`) only the base run, the seed,
the scatters and the run range, so the runs are drawn, validated and built where they
are simulated; for a list of runs (sweeps, studies) the runs themselves
(:class:`SpecSlice`). It sends back a :class:`Chunk`: the reports (``want='reports'``)
or the records already encoded for the outputs (``want='records'``,
:class:`~synchro_ros.studies.batch_output.RecordBlock`), and the refused draws per key.
"""

from dataclasses import dataclass, field
import os
import signal
from typing import Any, Dict, Iterator, List, Optional, Sequence, Tuple

from synchro_ros.studies.batch_output import encode_records, RecordBlock, records
from synchro_ros.studies.batch_runs import (BatchInterrupted, Progress, Report, run_many,
                                            RunOptions, RunSpec)
from synchro_ros.studies.run_slices import Drawn

WANTS = ('reports', 'records')
CHUNKS_PER_WORKER = 8   # a chunk takes 1 / (8 * workers) of the runs left


@dataclass(frozen=True)
class SpecSlice:
    """Runs ``start``, ``start + 1``, ... given as specs (a slice of a list of runs)."""

    start: int
    specs: Tuple[RunSpec, ...]

    @property
    def stop(self) -> int:
        """Return the index after the last run."""
        return self.start + len(self.specs)

    def draw(self) -> Drawn:
        """Return the runs (nothing to draw)."""
        return Drawn(list(self.specs))


def slice_of(runs: Any, start: int, stop: int) -> Any:
    """Return runs ``start`` to ``stop - 1`` of a batch: its own slice, or a SpecSlice."""
    if hasattr(runs, 'slice'):
        return runs.slice(start, stop)
    return SpecSlice(start, tuple(runs[start:stop]))


@dataclass
class Chunk:
    """The outcome of consecutive runs ``start``, ``start + 1``, ... (``runs`` of them)."""

    start: int
    runs: int
    reports: Optional[List[Report]] = None
    records: Optional[RecordBlock] = None
    redrawn: Dict[str, int] = field(default_factory=dict)   # refused draws per key
    clipped: Dict[str, int] = field(default_factory=dict)


def _totals(per_run: Dict[int, Dict[str, int]], stop: int) -> Dict[str, int]:
    out: Dict[str, int] = {}
    for run, keys in per_run.items():
        if run < stop:
            for key, n in keys.items():
                out[key] = out.get(key, 0) + n
    return out


def make_chunk(start: int, drawn: Drawn, reports: Sequence[Report], want: str) -> Chunk:
    """Return the chunk of the first ``len(reports)`` runs of ``drawn`` (from ``start``)."""
    n = len(reports)
    stop = start + n
    chunk = Chunk(start, n, redrawn=_totals(drawn.redrawn, stop),
                  clipped=_totals(drawn.clipped, stop))
    if want == 'records':
        chunk.records = encode_records(records(drawn.specs[:n], reports, start))
    else:
        chunk.reports = list(reports)
    return chunk


def _kill_hook(hook: Optional[str], start: int, stop: int) -> None:
    """Kill this worker once if it runs the run of ``hook`` ("RUN:MARKER", for tests)."""
    if hook:
        run, _, marker = hook.partition(':')
        if start <= int(run) < stop and not os.path.exists(marker):
            open(marker, 'w').close()
            os.kill(os.getpid(), signal.SIGKILL)


def run_part(part: Any, options: RunOptions, want: str, hook: Optional[str] = None) -> Chunk:
    """
    Draw and run one slice in a worker; return its chunk.

    :param hook: the parent's kill-hook variable (tests: a worker that dies)
    """
    _kill_hook(hook, part.start, part.stop)
    drawn = part.draw()
    return make_chunk(part.start, drawn, run_many(drawn.specs, options), want)


def run_here(part: Any, options: RunOptions, want: str, total: int,
             progress: Optional[Progress]) -> Tuple[Chunk, bool]:
    """
    Draw and run one slice in this process, run by run.

    :return: the chunk, and whether Ctrl-C stopped it (the chunk of the finished runs)
    """
    drawn = part.draw()
    start = part.start
    shifted = None if progress is None else (lambda d, _t: progress(start + d, total))
    try:
        reports = run_many(drawn.specs, options, progress=shifted)
    except BatchInterrupted as stop:
        return make_chunk(start, drawn, stop.reports, want), True
    return make_chunk(start, drawn, reports, want), False


def spans(total: int, workers: int, smallest: int, largest: int,
          size: Optional[int] = None) -> Iterator[Tuple[int, int]]:
    """
    Yield ``(start, stop)`` of consecutive chunks of ``total`` runs.

    ``size`` fixes the runs per chunk; else each chunk takes a share of what is left
    (1 / (CHUNKS_PER_WORKER * workers) of it, within [smallest, largest]), so the chunks shrink
    towards the end and the workers finish together.
    """
    start = 0
    while start < total:
        share = -(-(total - start) // (CHUNKS_PER_WORKER * workers))
        n = size or max(smallest, min(largest, share))
        yield start, min(total, start + n)
        start += n
