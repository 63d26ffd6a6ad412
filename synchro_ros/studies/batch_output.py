"""
The outputs of a batch, built incrementally: records, summary, CSV, JSON, progress bar.

:class:`Collector` takes the reports of a batch chunk by chunk, in run order, and keeps
only what its outputs need: one float per numeric key per run (for the statistics), the
counts of outcomes and mesh situations, and the records themselves spooled to a
temporary file (read back for the CSV, the JSON and the table). So 10⁶ runs hold a few
tens of MB, never time series. Its summary, CSV and JSON are byte for byte those of
:func:`summarize`, :func:`write_csv` and :func:`to_json` over the same records.

No matplotlib here: the module is pure (numpy and the model).
"""

from array import array
import csv
from dataclasses import dataclass
import json
import math
import pickle
import tempfile
import time
from typing import Any, Dict, Iterator, List, Mapping, Optional, Sequence, TextIO, Tuple

import numpy as np

from synchro_ros.errors import OutputError
from synchro_ros.model import REPORT_KEYS
from synchro_ros.studies.common import csv_cell

STAT_NAMES = ('mean', 'std', 'min', 'max', 'p5', 'p95')
Report = Optional[Dict[str, Any]]


def records(specs: Sequence[Any], reports: Sequence[Report],
            start: int = 0) -> List[Dict[str, Any]]:
    """Return one flat record per finished run: run index, inputs, status, report keys."""
    out = []
    for i, (spec, report) in enumerate(zip(specs, reports), start):
        rec: Dict[str, Any] = {'run': i}
        rec.update(spec.inputs)
        rec.update(spec.columns())
        rec['status'] = report['outcome'] if report else 'no_report'
        rec.update(report or {'mesh_angle_rad': spec.mesh_angle_rad})
        out.append(rec)
    return out


def _numeric(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and \
        math.isfinite(value)


def _statistics(values: np.ndarray) -> Dict[str, Any]:
    p5, p95 = np.percentile(values, [5.0, 95.0])
    return {'n': int(values.size), 'mean': float(values.mean()), 'std': float(values.std()),
            'min': float(values.min()), 'max': float(values.max()),
            'p5': float(p5), 'p95': float(p95)}


def summarize(recs: Sequence[Mapping[str, Any]]) -> Dict[str, Any]:
    """
    Return summary statistics of a batch.

    ``runs``, the number of each ``status``, and for each numeric key (report keys and
    inputs) its ``n`` and mean, std, min, max, p5, p95 over the runs that have it.
    """
    collector = Collector(spool=False)
    collector.add_records(recs)
    return collector.summary()


def order_columns(seen: Sequence[str]) -> List[str]:
    """Return the CSV columns of keys ``seen`` (in order of appearance)."""
    head = [k for k in seen if k not in REPORT_KEYS and not k.startswith('phase_start_s.')]
    report = [k for k in REPORT_KEYS if k in seen]
    phases = [k for k in seen if k.startswith('phase_start_s.')]
    return head + report + phases


def column_names(recs: Sequence[Mapping[str, Any]]) -> List[str]:
    """Return the CSV columns: run, inputs and status first, report keys in their order."""
    seen: List[str] = []
    for rec in recs:
        seen.extend(k for k in rec if k not in seen)
    return order_columns(seen)


def _write_rows(path: str, columns: Sequence[str], recs: Any) -> None:
    try:
        with open(path, 'w', newline='') as out:
            writer = csv.writer(out)
            writer.writerow(columns)
            for rec in recs:
                writer.writerow([csv_cell(rec.get(k)) for k in columns])
    except OSError as err:
        raise OutputError(f'cannot write --csv {path!r}: {err.strerror}') from None


def write_csv(path: str, recs: Sequence[Mapping[str, Any]]) -> None:
    """
    Write one row per run (empty cells for keys a run does not have).

    :raises OutputError: if the file cannot be written
    """
    _write_rows(path, column_names(recs), recs)


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def _dumps(value: Any) -> str:
    return json.dumps(_json_safe(value), allow_nan=False, default=str)


def to_json(recs: Sequence[Mapping[str, Any]], summary: Mapping[str, Any],
            **extra: Any) -> str:
    """Return ``{"runs": [...], "summary": {...}}`` (plus ``extra``) as one JSON line."""
    doc = {'runs': list(recs), 'summary': dict(summary)}
    doc.update(extra)
    return _dumps(doc)


@dataclass(frozen=True)
class RecordBlock:
    """
    Records of consecutive runs encoded for :meth:`Collector.add_block` (compact to send).

    ``keys`` in order of first appearance, ``values`` the float64 bytes of each numeric
    key (the runs that have it, in order), ``pickled`` the records one pickle after another.
    """

    runs: int
    keys: Tuple[str, ...]
    values: Dict[str, bytes]
    statuses: Dict[str, int]
    situations: Dict[str, int]
    pickled: bytes = b''


def encode_records(recs: Sequence[Mapping[str, Any]], pickled: bool = True) -> RecordBlock:
    """Return ``recs`` as a :class:`RecordBlock` (``pickled``: with the records too)."""
    seen: Dict[str, None] = {}
    values: Dict[str, array] = {}
    statuses: Dict[str, int] = {}
    situations: Dict[str, int] = {}
    for rec in recs:
        status = rec['status']
        statuses[status] = statuses.get(status, 0) + 1
        if 'mesh_situation' in rec:
            sit = rec['mesh_situation']
            situations[sit] = situations.get(sit, 0) + 1
        for key, value in rec.items():
            seen.setdefault(key, None)
            if key != 'run' and _numeric(value):
                values.setdefault(key, array('d')).append(float(value))
    data = b''.join(pickle.dumps(rec, protocol=pickle.HIGHEST_PROTOCOL) for rec in recs) \
        if pickled else b''
    return RecordBlock(len(recs), tuple(seen), {k: v.tobytes() for k, v in values.items()},
                       statuses, situations, data)


class Collector:
    """
    The outputs of a batch, fed chunk by chunk in run order (gaps allowed).

    ``spool=False`` keeps no records (statistics only).
    """

    def __init__(self, spool: bool = True) -> None:
        self._spool = tempfile.TemporaryFile() if spool else None
        self._seen: Dict[str, None] = {}
        self._values: Dict[str, array] = {}
        self.statuses: Dict[str, int] = {}
        self.situations: Dict[str, int] = {}
        self.runs = 0
        self.extra: Dict[str, Any] = {}

    def add(self, start: int, specs: Sequence[Any], reports: Sequence[Report]) -> None:
        """Add the reports of runs ``start``, ``start + 1``, ... of ``specs``."""
        self.add_block(encode_records(records(specs, reports, start), self._spool is not None))

    def add_records(self, recs: Sequence[Mapping[str, Any]]) -> None:
        """Add finished records (as :func:`records` makes them)."""
        self.add_block(encode_records(recs, self._spool is not None))

    def add_block(self, block: 'RecordBlock') -> None:
        """Add records encoded by :func:`encode_records` (in a worker), as add_records."""
        self.runs += block.runs
        for counts, more in ((self.statuses, block.statuses),
                             (self.situations, block.situations)):
            for key, n in more.items():
                counts[key] = counts.get(key, 0) + n
        for key in block.keys:
            self._seen.setdefault(key, None)
        for key, values in block.values.items():
            self._values.setdefault(key, array('d')).frombytes(values)
        if self._spool is not None:
            self._spool.write(block.pickled)

    def columns(self) -> List[str]:
        """Return the CSV columns of the records so far."""
        return order_columns(list(self._seen))

    def summary(self) -> Dict[str, Any]:
        """Return what :func:`summarize` returns for the records so far (plus ``extra``)."""
        out: Dict[str, Any] = {'runs': self.runs, 'status': dict(self.statuses),
                               'mesh_situation': dict(self.situations), 'statistics': {}}
        for key in self.columns():
            if key in self._values:
                out['statistics'][key] = _statistics(
                    np.frombuffer(self._values[key], dtype=float))
        out.update(self.extra)
        return out

    def records(self) -> Iterator[Dict[str, Any]]:
        """Yield the spooled records in the order they came."""
        if self._spool is None:
            return
        self._spool.flush()
        self._spool.seek(0)
        while True:
            try:
                yield pickle.load(self._spool)
            except EOFError:
                break
        self._spool.seek(0, 2)

    def write_csv(self, path: str) -> None:
        """
        Write the records as :func:`write_csv` does.

        :raises OutputError: if the file cannot be written
        """
        _write_rows(path, self.columns(), self.records())

    def write_json(self, stream: TextIO, **extra: Any) -> None:
        """Write what :func:`to_json` returns, streaming the runs, and a newline."""
        stream.write('{"runs": [')
        for i, rec in enumerate(self.records()):
            stream.write((', ' if i else '') + _dumps(rec))
        stream.write('], "summary": ' + _dumps(self.summary()))
        for key, value in extra.items():
            stream.write(', ' + json.dumps(key) + ': ' + _dumps(value))
        stream.write('}\n')

    def close(self) -> None:
        """Delete the spool."""
        if self._spool is not None:
            self._spool.close()
            self._spool = None


class ProgressBar:
    """A one-line progress bar on a terminal stream; silent when it is not a TTY."""

    def __init__(self, stream: TextIO, label: str = 'runs', width: int = 30) -> None:
        self.stream = stream
        self.label = label
        self.width = width
        self.enabled = bool(getattr(stream, 'isatty', lambda: False)())
        self.start = time.monotonic()
        self._line_open = False

    def __call__(self, done: int, total: int) -> None:
        """Redraw the bar for ``done`` of ``total``."""
        if not self.enabled or total <= 0:
            return
        filled = int(self.width * done / total)
        elapsed = time.monotonic() - self.start
        self.stream.write(f'\r[{"#" * filled}{"." * (self.width - filled)}] {done}/{total} '
                          f'{self.label} {elapsed:.1f} s')
        self._line_open = done < total
        if not self._line_open:
            self.stream.write('\n')
        self.stream.flush()

    def close(self) -> None:
        """End the line if the bar was drawn and not finished."""
        if self._line_open:
            self.stream.write('\n')
            self.stream.flush()
            self._line_open = False
