"""
The twin's recording path: the pure-Python ``mcap`` writer against foxglove-sdk's.

Issue #15 asked to weigh foxglove-sdk's MCAP writer (Rust, behind ``foxglove.open_mcap``)
for the twin's recording and to keep whichever is faster *with identical files for
readers*. This prints, side by side in one run:

- the CPU time per ``joint_states`` message (the twin's 1 kHz stream, its real bytes) of
  ``SessionWriter.add_message`` (what the twin calls), of the bare ``mcap`` Writer it
  wraps, and of ``foxglove.Channel.log`` into an ``MCAPWriter`` (zstd, 4 MiB chunks for
  both; the SDK's compression on the calling thread), in a tight loop and with a model
  step between messages (as in the twin, where the step evicts the writer's caches);
- what a reader sees differ between the two files: header library, message sequence
  and publish time, and whether every message's bytes and log time agree.

    python benchmarks/bench_mcap_writer.py [--messages 20000] [--runs 5]
"""

import argparse
import itertools
import os
import pathlib
import statistics
import sys
import tempfile
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from mcap.reader import make_reader  # noqa: E402
from mcap.writer import Writer  # noqa: E402
from synchro_ros.io import msg_schema  # noqa: E402
from synchro_ros.io.config import load_preset  # noqa: E402
from synchro_ros.io.session_writer import SessionWriter, WriterConfig  # noqa: E402
from synchro_ros.io.twin_session import encode_joints  # noqa: E402
from synchro_ros.model import Synchronizer  # noqa: E402

TOPIC, TYPE = '/joint_states', 'sensor_msgs/msg/JointState'
CHUNK = 4 << 20


def _messages(n: int) -> list:
    """Return ``n`` (log time ns, CDR bytes) of the car preset's joint_states."""
    preset = load_preset('passenger_car')
    sync = Synchronizer(preset.params, preset.initial)
    out = []
    for i in range(n):
        sync.advance(1e-3, 60.0 if (i // 500) % 2 else 0.0)
        out.append((i * 1_000_000, encode_joints(i * 1_000_000, sync.y.tolist(), sync.f)))
    return out


def _between(sync: Synchronizer):
    """Return the work done between two messages: one model step (None: tight loop)."""
    return None if sync is None else (lambda: sync.advance(1e-3, 0.0))


def _session_writer(path: pathlib.Path, msgs: list, step) -> float:
    writer = SessionWriter(WriterConfig(directory=path.parent, chunk_size_bytes=CHUNK,
                                        fsync=False), name=path.stem, allow_suffix=False)
    writer.open()
    writer.add_topic(TOPIC, TYPE)
    cpu = 0.0
    for t, data in msgs:
        if step:
            step()
        c = time.process_time()
        writer.add_message(TOPIC, data, t)
        cpu += time.process_time() - c
    writer.finish()
    return cpu / len(msgs)


def _bare_mcap(path: pathlib.Path, msgs: list, step) -> float:
    with open(path, 'wb') as stream:
        writer = Writer(stream, chunk_size=CHUNK)
        writer.start('ros2', 'bench')
        schema = writer.register_schema(TYPE, 'ros2msg',
                                        msg_schema.message_definition(TYPE).encode())
        channel = writer.register_channel(TOPIC, 'cdr', schema, {})
        cpu = 0.0
        for t, data in msgs:
            if step:
                step()
            c = time.process_time()
            writer.add_message(channel, t, data, t, 0)
            cpu += time.process_time() - c
        writer.finish()
    return cpu / len(msgs)


def _foxglove(path: pathlib.Path, msgs: list, step) -> float:
    import foxglove
    from foxglove.mcap import MCAPWriteOptions
    context = foxglove.Context()
    writer = foxglove.open_mcap(path, allow_overwrite=True, context=context,
                                writer_options=MCAPWriteOptions(
                                    profile='ros2', chunk_size=CHUNK, compression_threads=0))
    channel = foxglove.Channel(TOPIC, message_encoding='cdr', context=context,
                               schema=foxglove.Schema(
                                   name=TYPE, encoding='ros2msg',
                                   data=msg_schema.message_definition(TYPE).encode()))
    cpu = 0.0
    for t, data in msgs:
        if step:
            step()
        c = time.process_time()
        channel.log(data, log_time=t)
        cpu += time.process_time() - c
    writer.close()
    return cpu / len(msgs)


def _read(path: pathlib.Path) -> tuple:
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        library = reader.get_header().library
        rows = [(m.log_time, m.publish_time, m.sequence, bytes(m.data))
                for _, _, m in reader.iter_messages()]
    return library, rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--messages', type=int, default=20000)
    ap.add_argument('--runs', type=int, default=5)
    args = ap.parse_args()
    try:
        import foxglove  # noqa: F401
    except ImportError:
        print("needs foxglove-sdk: pip install '.[live]'", file=sys.stderr)
        return 2
    print(f'load average {os.getloadavg()[0]:.2f}; {args.messages} joint_states messages '
          f'({len(_messages(1)[0][1])} bytes each), {args.runs} interleaved runs')
    msgs = _messages(args.messages)
    preset = load_preset('passenger_car')
    writers = {'SessionWriter (mcap, Python)': _session_writer,
               'mcap Writer alone': _bare_mcap,
               'foxglove-sdk MCAPWriter': _foxglove}
    files = itertools.count()
    with tempfile.TemporaryDirectory() as tmp:
        for label, sync in (('tight loop', None),
                            ('a model step between messages',
                             Synchronizer(preset.params, preset.initial))):
            cpu = {name: [] for name in writers}
            for run in range(args.runs):
                for name, write in writers.items():
                    path = pathlib.Path(tmp) / f'run{next(files)}.mcap'
                    cpu[name].append(write(path, msgs, _between(sync)))
            base = statistics.median(cpu['SessionWriter (mcap, Python)'])
            print(f'\n{label}: CPU per message, median of {args.runs} (min-max)')
            for name, values in cpu.items():
                med = statistics.median(values)
                print(f'  {name:30s} {med * 1e6:6.2f} us ({min(values) * 1e6:.2f}-'
                      f'{max(values) * 1e6:.2f})  {med / base:5.2f}x SessionWriter')
        ours, sdk = pathlib.Path(tmp) / 'ours.mcap', pathlib.Path(tmp) / 'sdk.mcap'
        _session_writer(ours, msgs[:1000], None)
        _foxglove(sdk, msgs[:1000], None)
        (lib_a, rows_a), (lib_b, rows_b) = _read(ours), _read(sdk)
    same_data = [a[3] for a in rows_a] == [b[3] for b in rows_b]
    same_log = [a[0] for a in rows_a] == [b[0] for b in rows_b]
    print('\nwhat a reader sees (1000 messages each):')
    print(f'  library       {lib_a!r} | {lib_b!r}')
    print(f'  data, log time identical: {same_data and same_log}')
    print(f'  sequence      first {[r[2] for r in rows_a[:3]]} | {[r[2] for r in rows_b[:3]]}')
    print('  publish time  settable apart from the log time: SessionWriter yes '
          "(synchro_record keeps the publisher's source stamp) | SDK no (Channel.log has "
          'log_time only)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
