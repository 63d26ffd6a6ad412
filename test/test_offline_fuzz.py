"""
Seeded fuzz of the offline tools with mutated session files.

Bit flips, truncations, overwritten byte runs and crafted records (a message's CDR
bytes mutated inside an otherwise valid file, so CRCs hold and the decoders and
validators are what is tested) go to ``synchro_info``, ``synchro_info --recover``,
``synchro_plot``, ``synchro_replay --resimulate`` and ``synchro_replay`` (playing),
each through its ``main(argv)`` in-process under a 20 s alarm. Every case must end
with exit 0 or 2 (``--resimulate`` may also give its verdict 1, beyond tolerance) and
at most one line on stderr: never a traceback (an exception out of ``main``), never
a hang.
"""

import contextlib
import io
import random
import signal
import struct

import pytest
from session_helpers import messages_of, simulated_session, write_messages
from synchro_ros.cli import info as info_cli
from synchro_ros.cli import plot as plot_cli
from synchro_ros.ros import replay_node

SEED = 20261216
CASE_TIMEOUT_S = 20

pytestmark = pytest.mark.timeout(300)


class Hang(Exception):
    """A case ran past its alarm."""


@pytest.fixture(scope='module')
def bases(tmp_path_factory):
    """One real session three ways: one zstd chunk, small lz4 chunks, small raw chunks."""
    tmp = tmp_path_factory.mktemp('bases')
    zstd = simulated_session(tmp / 'zstd.mcap')
    messages = messages_of(zstd)
    return {'zstd': zstd,
            'lz4': write_messages(tmp / 'lz4.mcap', messages, 'lz4', chunk_size=4096),
            'none': write_messages(tmp / 'none.mcap', messages, 'none', chunk_size=4096),
            'messages': messages}


def _mutate_bytes(rng: random.Random, data: bytes) -> bytes:
    out = bytearray(data)
    kind = rng.choice(('flip', 'flip', 'truncate', 'overwrite'))
    if kind == 'flip':
        for _ in range(rng.randint(1, 3)):
            out[rng.randrange(len(out))] ^= 1 << rng.randrange(8)
    elif kind == 'truncate':
        del out[rng.randrange(len(out)):]
    else:
        at = rng.randrange(len(out))
        out[at:at + rng.randint(1, 64)] = bytes(rng.randrange(256)
                                                for _ in range(rng.randint(1, 64)))
    return bytes(out)


def _mutate_message(rng: random.Random, data: bytes) -> bytes:
    kind = rng.choice(('flip', 'truncate', 'extend', 'count', 'float'))
    out = bytearray(data)
    if kind == 'flip' and out:
        out[rng.randrange(len(out))] ^= 1 << rng.randrange(8)
    elif kind == 'truncate':
        del out[rng.randrange(len(out) + 1):]
    elif kind == 'extend':
        out += bytes(rng.randrange(256) for _ in range(rng.randint(1, 40)))
    elif kind == 'count' and len(out) >= 8:   # a length or count field gone wild
        at = 4 + 4 * rng.randrange((len(out) - 4) // 4)
        out[at:at + 4] = struct.pack('<I', rng.choice((0, 1, 2 ** 31, 2 ** 32 - 1)))
    elif len(out) >= 12:                        # a float gone NaN, inf, huge or tiny
        at = 4 + 8 * rng.randrange((len(out) - 4) // 8)
        value = rng.choice((float('nan'), float('inf'), -1e300, 1e-300, 0.0, -1.0))
        out[at:at + 8] = struct.pack('<d', value)
    return bytes(out)


def _crafted(rng: random.Random, bases, path):
    messages = bases['messages']
    victims = set(rng.sample(range(len(messages)), rng.randint(1, 3)))
    if rng.random() < 0.5:   # aim at the records re-simulation trusts most
        victims.add(rng.choice([i for i, m in enumerate(messages)
                                if m[0].endswith(('model_config', 'applied_command'))]))

    def mutate(i, msg):
        topic, type_name, data, log_ns = msg
        if i in victims:
            data = _mutate_message(rng, data)
            if rng.random() < 0.2:
                log_ns = rng.choice((0, 2 ** 63 - 1, log_ns * 1000))
        return topic, type_name, data, log_ns

    return write_messages(path, messages, rng.choice(('zstd', 'lz4', 'none')),
                          chunk_size=rng.choice((2048, 1 << 20)), mutate=mutate)


def _alarm(signum, frame):
    raise Hang()


def _run(main, argv):
    """Return (exit status, stderr) of one in-process run."""
    err = io.StringIO()
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(CASE_TIMEOUT_S)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                status = main(argv)
            except SystemExit as exc:
                status = exc.code
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return status, err.getvalue()


def _cases(bases, tmp_path, count):
    rng = random.Random(SEED)
    for i in range(count):
        path = tmp_path / f'case{i}.mcap'
        if i % 3 == 2:
            _crafted(rng, bases, path)
            kind = 'crafted'
        else:
            base = bases[rng.choice(('zstd', 'lz4', 'none'))]
            path.write_bytes(_mutate_bytes(rng, base.read_bytes()))
            kind = 'bytes'
        yield i, kind, path, rng


@pytest.mark.filterwarnings('error::RuntimeWarning')   # an overflow is a failure too
def test_fuzz_offline_tools(bases, tmp_path):
    import rclpy   # noqa: F401 - loaded once, outside the per-case alarm
    failures = []
    tally = {}
    for i, kind, path, rng in _cases(bases, tmp_path, 240):
        out = tmp_path / f'out{i}'
        runs = [('info', info_cli.main, [str(path)]),
                ('recover', info_cli.main, [str(path), '--recover', f'{out}.mcap']),
                ('resimulate', replay_node.main, [str(path), '--resimulate'])]
        if i % 4 == 0:
            runs.append(('plot', plot_cli.main, [str(path), '--out', f'{out}.png']))
        if i % 8 == 1:
            runs.append(('replay', replay_node.main,
                         [str(path), '--rate', '1000', '--linger', '0', '--max-gap', '0.05']))
        for tool, main, argv in runs:
            try:
                status, err = _run(main, argv)
            except Hang:
                failures.append(f'case {i} ({kind}) {tool}: no end within {CASE_TIMEOUT_S} s')
                continue
            except Exception as exc:  # noqa: B902 - a traceback is the failure sought
                failures.append(f'case {i} ({kind}) {tool}: {type(exc).__name__}: {exc}')
                continue
            allowed = (0, 1, 2) if tool == 'resimulate' else (0, 2)
            lines = [line for line in err.splitlines() if '[WARN]' not in line]
            if status not in allowed or len(lines) > (1 if status else 0):
                failures.append(f'case {i} ({kind}) {tool}: exit {status}: {err[:300]!r}')
            tally[(tool, status)] = tally.get((tool, status), 0) + 1
    assert not failures, '\n'.join(failures[:20])
    # The fuzz reached both sides: damaged files refused and intact ones read.
    assert tally.get(('info', 2), 0) > 50 and tally.get(('info', 0), 0) > 20, tally
    assert tally.get(('recover', 0), 0) > 20, tally
