"""
The ring's health ledger: friction work, temperature, clashes and aborted shifts.

:class:`RingHealth` adds up every shift report of one synchronizer ring and is kept
across resets and, in a state file (JSON, written atomically: a temporary file in the
same directory, flushed and synced, then renamed over the old one), across restarts.
A missing file starts a fresh ledger; a file that cannot be read or is not a ledger of
this format is reported in one line and a fresh ledger starts (the file is replaced at
the next write). The format (``synchro_ros/health`` version 1) is in docs/interfaces.md.
"""

from dataclasses import asdict, dataclass, fields
import json
import math
import os
from pathlib import Path
import tempfile
from typing import Any, Dict, Mapping, Optional, Tuple

from synchro_ros.errors import one_line, SessionFileError
from synchro_ros.io import cdr

FORMAT, VERSION = 'synchro_ros/health', 1
MAX_STATE_BYTES = 1 << 20
COUNTS = ('shifts', 'engaged', 'clashes', 'aborted')
FIGURES = ('cumulative_friction_work_j', 'cumulative_specific_friction_work_j_mm2',
           'last_friction_work_j', 'last_specific_friction_work_j_mm2',
           'max_specific_friction_work_j_mm2', 'peak_ring_temperature_k')


@dataclass
class RingHealth:
    """
    The ledger of one ring (``ring``: the twin's fully qualified node name).

    Counts are whole shifts; works are the reports' ``cone_friction_work_j`` and
    ``specific_friction_work_j_mm2``; the peak temperature is the hottest the ring got.
    """

    ring: str
    shifts: int = 0
    engaged: int = 0
    clashes: int = 0
    aborted: int = 0
    cumulative_friction_work_j: float = 0.0
    cumulative_specific_friction_work_j_mm2: float = 0.0
    last_friction_work_j: float = 0.0
    last_specific_friction_work_j_mm2: float = 0.0
    max_specific_friction_work_j_mm2: float = 0.0
    peak_ring_temperature_k: float = 0.0

    def note(self, report: Mapping[str, Any], peak_temperature_k: float) -> None:
        """
        Add one shift report.

        :param report: a shift report of the model.
        :param peak_temperature_k: the ring's highest temperature in that shift [K].
        """
        self.shifts += 1
        outcome = report.get('outcome')
        self.engaged += outcome == 'engaged'
        self.clashes += outcome == 'clash'
        self.aborted += outcome == 'aborted'
        work = _finite(report.get('cone_friction_work_j'))
        specific = _finite(report.get('specific_friction_work_j_mm2'))
        self.last_friction_work_j, self.last_specific_friction_work_j_mm2 = work, specific
        self.cumulative_friction_work_j += work
        self.cumulative_specific_friction_work_j_mm2 += specific
        self.max_specific_friction_work_j_mm2 = max(self.max_specific_friction_work_j_mm2,
                                                    specific)
        self.peak_ring_temperature_k = max(self.peak_ring_temperature_k,
                                           _finite(peak_temperature_k))

    def to_dict(self) -> dict:
        """Return the state file's document."""
        return {'format': FORMAT, 'version': VERSION, **asdict(self)}

    @classmethod
    def from_dict(cls, doc: Any, ring: str) -> 'RingHealth':
        """
        Read a state file's document, every field checked.

        :raises ValueError: naming what is wrong.
        """
        if not isinstance(doc, dict) or doc.get('format') != FORMAT:
            raise ValueError(f'not a {FORMAT} document')
        if doc.get('version') != VERSION:
            raise ValueError(f'version {doc.get("version")!r} is not {VERSION}')
        if doc.get('ring') != ring:
            raise ValueError(f'it is the ledger of {doc.get("ring")!r}, not {ring!r}')
        values = {}
        for f in fields(cls):
            if f.name == 'ring':
                continue
            value = doc.get(f.name)
            if f.name in COUNTS:
                ok = isinstance(value, int) and not isinstance(value, bool) and value >= 0
            else:
                ok = isinstance(value, (int, float)) and not isinstance(value, bool) \
                    and math.isfinite(value) and value >= 0.0
            if not ok:
                raise ValueError(f'{f.name} = {str(value)[:40]!r} is not a count or figure')
            values[f.name] = float(value) if f.name in FIGURES else value
        return cls(ring=ring, **values)


def _finite(value: Any) -> float:
    return float(value) if isinstance(value, (int, float)) and math.isfinite(value) else 0.0


def load(path: Optional[str], ring: str) -> Tuple[RingHealth, Optional[str]]:
    """
    Return the ledger kept in ``path`` and a one-line note when it starts afresh.

    :param path: the state file; empty or None: no file, a fresh ledger, no note.
    :param ring: the ring the ledger must belong to.
    :return: (ledger, None) when read; (fresh ledger, why) when missing or unreadable.
    """
    if not path:
        return RingHealth(ring), None
    try:
        with open(path, 'rb') as f:
            data = f.read(MAX_STATE_BYTES + 1)
    except FileNotFoundError:
        return RingHealth(ring), f'health state file {path} does not exist: a fresh ledger'
    except OSError as err:
        return RingHealth(ring), (f'health state file {path} cannot be read '
                                  f'({err.strerror or err}): a fresh ledger')
    try:
        if len(data) > MAX_STATE_BYTES:
            raise ValueError(f'larger than {MAX_STATE_BYTES} bytes')
        return RingHealth.from_dict(json.loads(data.decode('utf-8')), ring), None
    except (ValueError, UnicodeDecodeError, RecursionError) as err:
        why = ' '.join(str(err).split())[:120]
        return RingHealth(ring), f'health state file {path} is corrupt ({why}): a fresh ledger'


def save(path: str, health: RingHealth) -> None:
    """
    Write the ledger to ``path`` atomically (a reader sees the old or the new file).

    :raises OSError: if it cannot be written (the old file is then unchanged).
    """
    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f'.{target.name}.', suffix='.tmp',
                               dir=str(target.parent) or '.')
    try:
        with os.fdopen(fd, 'w', encoding='utf-8') as f:
            json.dump(health.to_dict(), f, indent=1, sort_keys=True)
            f.write('\n')
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def encode_message(doc: Mapping[str, Any]) -> bytes:
    """Return the session's ``<node>/health`` message: the ledger as JSON in a String."""
    return cdr.encode_string(json.dumps(doc, sort_keys=True))


def decode_message(data: bytes) -> Dict[str, Any]:
    """
    Read a ``<node>/health`` message.

    :raises SessionFileError: unless it is a JSON object.
    """
    try:
        doc = json.loads(cdr.decode_string(data))
    except (ValueError, RecursionError) as err:
        raise SessionFileError(f'health is not JSON ({one_line(err, 80)})') from None
    if not isinstance(doc, dict):
        raise SessionFileError('health is not a JSON object')
    return doc
