"""Session files for the attack and fuzz tests: a real run, rewritten, mutated, crafted."""

from pathlib import Path
from typing import Callable, Iterable, List, Optional, Sequence, Tuple

from synchro_ros.io import session_reader, twin_session
from synchro_ros.io.config import load_preset
from synchro_ros.io.offline_session import write_simulation
from synchro_ros.io.session_writer import SessionWriter, WriterConfig
from synchro_ros.model import simulate, StepProfile

NODE = '/t'
Msg = Tuple[str, str, bytes, int]   # topic, type, CDR bytes, log time [ns]


def simulated_session(path: Path, seed: int = 5) -> Path:
    """Write a real offline session (synchro_sim --mcap) of one shift."""
    preset = load_preset('passenger_car')
    res = simulate(preset.params, StepProfile(70.0), preset.initial, 0.1, seed=seed)
    return write_simulation(path, res, preset.params, preset.initial, 0.1, seed)


def messages_of(path: Path) -> List[Msg]:
    """Return every message of a session file, in log-time order."""
    return [(m.topic, m.type_name, m.data, m.log_time_ns)
            for m in session_reader.iter_messages(path)]


def write_messages(path: Path, messages: Iterable[Msg], compression: str = 'zstd',
                   chunk_size: int = 4 * 1024 * 1024,
                   mutate: Optional[Callable[[int, Msg], Msg]] = None) -> Path:
    """Write messages as a new session file (optionally changing message ``i``)."""
    path = Path(path)
    writer = SessionWriter(WriterConfig(directory=path.parent, compression=compression,
                                        chunk_size_bytes=chunk_size, fsync=False),
                           name=path.name, allow_suffix=False)
    with writer:
        for i, msg in enumerate(messages):
            topic, type_name, data, log_ns = mutate(i, msg) if mutate else msg
            if not writer.has_topic(topic):
                writer.add_topic(topic, type_name, '[]', type_hash='', definition='')
            writer.add_message(topic, data, log_ns)
    return writer.path


def crafted_session(path: Path, config: bytes, commands: Sequence[Sequence[float]],
                    stamps_ns: Sequence[int] = (0, 2_000_000_000)) -> Path:
    """Write a twin-like session: one model_config, these commands, joint states."""
    zero = {'cone_torque_nm': 0.0, 'driveline_torque_nm': 0.0, 'sleeve_force_n': 0.0}
    messages: List[Msg] = [(twin_session.config_topic(NODE), twin_session.CONFIG_TYPE,
                            config, 0)]
    messages += [(twin_session.command_topic(NODE), twin_session.COMMAND_TYPE,
                  twin_session.encode_command(*c), int(c[0] * 1e9)) for c in commands]
    limit = 2 ** 31 * 10 ** 9      # a header stamp holds int32 seconds
    messages += [(f'{NODE}/joint_states', 'sensor_msgs/msg/JointState',
                  twin_session.encode_joints(t if t < limit else 0, [0.0] * 25, zero), t)
                 for t in stamps_ns]
    return write_messages(path, messages)


def good_config(mesh_angle_rad: float = 0.1) -> bytes:
    """Return a valid model_config message of the passenger car."""
    preset = load_preset('passenger_car')
    return twin_session.encode_config(preset.params, preset.initial, mesh_angle_rad, 0,
                                      'force', 0.0)


def chunk_offsets(path: Path) -> List[Tuple[int, int]]:
    """Return (start, length) of every chunk record of a finished file."""
    from mcap.reader import make_reader
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    return [(ci.chunk_start_offset, ci.chunk_length) for ci in summary.chunk_indexes]
