"""
The offline reproducers of issue 11 as regression tests.

Damaged and crafted session files, YAML bombs, oversized requests: each must give one
line on stderr and exit 2 (or a bounded, correct result), never a traceback or a hang.
"""

import math
from pathlib import Path
import subprocess
import sys
import time

import pytest
from session_helpers import (chunk_offsets, crafted_session, good_config, messages_of,
                             simulated_session, write_messages)
from synchro_ros.cli import info as info_cli
from synchro_ros.cli import plot as plot_cli
from synchro_ros.cli import sim as sim_cli
from synchro_ros.errors import ConfigError, SessionFileError
from synchro_ros.io import cdr, config, session_reader, twin_session
from synchro_ros.io.resimulate import resimulate
from synchro_ros.ros import replay_node

pytestmark = pytest.mark.timeout(120)


def _one_line_exit(capsys, code, status=2):
    err = capsys.readouterr().err
    assert code == status, err
    assert 'Traceback' not in err and err.count('\n') == 1, err
    return err


@pytest.fixture(scope='module')
def shift_session(tmp_path_factory):
    return simulated_session(tmp_path_factory.mktemp('s') / 'shift.mcap')


@pytest.fixture(scope='module')
def chunked(tmp_path_factory, shift_session):
    """Return the same session in many small chunks (so damage hits one of several)."""
    path = tmp_path_factory.mktemp('c') / 'chunked.mcap'
    return write_messages(path, messages_of(shift_session), chunk_size=2048)


def _flip(src: Path, dst: Path, offset: int, mask: int = 0x04) -> Path:
    data = bytearray(src.read_bytes())
    data[offset] ^= mask
    dst.write_bytes(bytes(data))
    return dst


# -- damaged files -------------------------------------------------------------------
def test_flipped_bit_in_a_chunk_is_one_line_exit_2_in_every_tool(
        tmp_path, capsys, shift_session):
    start, length = chunk_offsets(shift_session)[0]
    for offset in (start + 97, start + length // 2):   # zstd error, CRC mismatch
        bad = _flip(shift_session, tmp_path / f'flip{offset}.mcap', offset)
        _one_line_exit(capsys, info_cli.main([str(bad)]))
        err = _one_line_exit(capsys, replay_node.main([str(bad), '--resimulate']))
        assert 'damaged' in err
        _one_line_exit(capsys, plot_cli.main([str(bad), '--out', str(tmp_path / 'o.png')]))
    assert info_cli.main([str(shift_session)]) == 0


def test_magic_only_and_damaged_summary(tmp_path, capsys, shift_session):
    magic = tmp_path / 'magic.mcap'
    magic.write_bytes(shift_session.read_bytes()[:8])
    data = bytearray(shift_session.read_bytes())
    at = data.rfind(b'sensor_msgs/msg/JointState')
    data[at:at + 2] = b'\xff\xfe'
    summary = tmp_path / 'summary.mcap'
    summary.write_bytes(bytes(data))
    for path in (magic, summary):
        _one_line_exit(capsys, info_cli.main([str(path)]))
        _one_line_exit(capsys, plot_cli.main([str(path), '--out', str(tmp_path / 'o.png')]))
        _one_line_exit(capsys, replay_node.main([str(path), '--resimulate']))


@pytest.mark.parametrize('text, reason', [
    ('{not json', 'not JSON'), ('[1, 2, 3]', 'not an object'),
    ('{"model_parameters": {}, "initial": {"input_speed_rad_s": "x"}}', 'input_speed'),
])
def test_bad_model_config_is_one_line(tmp_path, capsys, text, reason):
    path = crafted_session(tmp_path / 'c.mcap', cdr.encode_string(text),
                           [(0.0, 1e-4, 70.0, 0.0)])
    err = _one_line_exit(capsys, replay_node.main([str(path), '--resimulate']))
    assert reason in err


def test_model_config_fields_are_validated():
    import json
    doc = json.loads(cdr.decode_string(good_config()))
    for key, value in (('mesh_angle_rad', 'inf'), ('seed', -1), ('seed', True),
                       ('actuation_mode', 'x'), ('time_offset_s', float('nan')),
                       ('stamp_offset_ns', -1), ('stamp_offset_ns', 1.5),
                       ('stamp_offset_ns', 2 ** 31 * 10 ** 9)):
        bad = dict(doc, **{key: value})
        with pytest.raises(SessionFileError, match=key):
            twin_session.decode_config(cdr.encode_string(json.dumps(bad)))
    assert twin_session.decode_config(good_config())['mesh_angle_rad'] == 0.1


def test_tiny_steps_and_step_budget_refused_before_stepping(tmp_path, capsys):
    tiny = crafted_session(tmp_path / 'tiny.mcap', good_config(),
                           [(0.0, 1e-9, 70.0, 0.0), (2.0, 0.0, 0.0, 0.0)])
    err = _one_line_exit(capsys, replay_node.main([str(tiny), '--resimulate']))
    assert 'step 1e-09 s' in err
    many = crafted_session(tmp_path / 'many.mcap', good_config(),
                           [(0.0, 1e-7, 70.0, 0.0), (2.0, 0.0, 0.0, 0.0)])
    start = time.monotonic()
    with pytest.raises(SessionFileError, match='20000000 model steps'):
        resimulate(many)
    assert time.monotonic() - start < 30   # refused up front, not after stepping
    # The plot draws without the re-simulated columns instead of stepping for ever.
    assert plot_cli.main([str(many), '--out', str(tmp_path / 'many.png')]) == 0
    err = _one_line_exit(capsys, replay_node.main([str(many), '--resimulate',
                                                   '--max-steps', '1000']))
    assert 'at most 1000' in err


# -- recovery ------------------------------------------------------------------------
def test_recover_skips_a_damaged_chunk_and_keeps_every_later_one(
        tmp_path, capsys, chunked):
    chunks = chunk_offsets(chunked)
    assert len(chunks) >= 6
    total = session_reader.read_summary(chunked).message_count
    start, length = chunks[1]
    bad = _flip(chunked, tmp_path / 'bad.mcap', start + length // 2)
    report = session_reader.recover(bad, tmp_path / 'out.mcap')
    assert report.chunks_kept == len(chunks) - 1 and report.damaged_regions == 1
    assert report.dropped_bytes == length
    lost = total - report.message_count
    assert 0 < lost < total / 3
    assert session_reader.verify(report.path) == report.message_count
    # Framing damaged too (the chunk's length field): the walk resynchronises.
    data = bytearray(chunked.read_bytes())
    data[start + 1:start + 9] = b'\xff' * 8
    (tmp_path / 'frame.mcap').write_bytes(bytes(data))
    assert info_cli.main([str(tmp_path / 'frame.mcap'), '--recover',
                          str(tmp_path / 'out2.mcap')]) == 0
    out = capsys.readouterr().out
    assert f'in {len(chunks) - 1} intact chunk(s)' in out and 'lost' in out


def test_recover_of_nothing_intact_exits_2_and_writes_nothing(
        tmp_path, capsys, shift_session):
    import random
    rng = random.Random(1)
    garbage = tmp_path / 'garbage.mcap'
    garbage.write_bytes(shift_session.read_bytes()[:8]
                        + bytes(rng.randrange(256) for _ in range(5000)))
    out = tmp_path / 'out.mcap'
    err = _one_line_exit(capsys, info_cli.main([str(garbage), '--recover', str(out)]))
    assert 'nothing recovered' in err and not out.exists()


# -- replay timing -------------------------------------------------------------------
def test_replay_cuts_a_2_31_s_gap_to_max_gap(tmp_path, ctx):
    import rclpy
    import threading
    path = crafted_session(tmp_path / 'gap.mcap', good_config(), [(0.0, 1e-4, 70.0, 0.0)],
                           stamps_ns=(0, 2 ** 31 * 10 ** 9))
    node = rclpy.create_node('gap_replay', context=ctx)
    try:
        player = replay_node.SessionPlayer(node, path, max_gap_s=0.2)
        start = time.monotonic()
        assert player.play_once(threading.Event()) == 4
        assert time.monotonic() - start < 10 and player.gaps_cut == 1
        with pytest.raises(ConfigError, match='max-gap'):
            replay_node.SessionPlayer(node, path, max_gap_s=math.inf)
    finally:
        node.destroy_node()


# -- configuration -------------------------------------------------------------------
def _bomb(path: Path) -> Path:
    lines = ['model:', '  a: &a {k0: 1, k1: 1, k2: 1, k3: 1, k4: 1, k5: 1, k6: 1, k7: 1}']
    for i in range(8):
        prev, cur = chr(97 + i), chr(98 + i)
        lines.append(f'  {cur}: &{cur} {{' + ', '.join(f'x{n}: *{prev}' for n in range(9))
                     + '}')
    path.write_text('\n'.join(lines) + '\n')
    assert path.stat().st_size < 1024
    return path


def test_yaml_alias_bomb_is_refused_without_expanding(tmp_path, capsys):
    bomb = _bomb(tmp_path / 'bomb.yaml')
    start = time.monotonic()
    with pytest.raises(ConfigError, match='anchors and aliases'):
        config.load_preset(str(bomb))
    assert time.monotonic() - start < 5
    err = _one_line_exit(capsys, sim_cli.main(['--model', str(bomb)]))
    assert len(err) < 400
    with pytest.raises(ConfigError, match='anchors and aliases'):
        config.load_yaml(bomb, 'params file')
    # The twin's params_file goes through the same loader.
    from synchro_ros.ros import twin_params
    with pytest.raises(ConfigError, match='anchors and aliases'):
        twin_params.load_params_file(bomb)


def test_yaml_size_type_and_encoding_errors_are_one_line(tmp_path, capsys):
    cases = {'list.yaml': b'model: [1,2,3]\n', 'binary.yaml': bytes(range(256)) * 4,
             'big.yaml': b'model: {}\n' + b'#' * config.MAX_YAML_BYTES,
             'deep.yaml': b'model: ' + b'[' * 5000 + b']' * 5000 + b'\n',
             'huge.yaml': ('model: {cone: {count: %s}}\n' % list(range(50000))).encode()}
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
        err = _one_line_exit(capsys, sim_cli.main(['--model', str(tmp_path / name)]))
        assert len(err) < 400, name


# -- requests ------------------------------------------------------------------------
@pytest.mark.parametrize('argv, reason', [
    (['--duration', '1e9'], 'longer than'), (['--sample', '1e-7'], 'samples'),
    (['--mesh-angle', 'inf'], 'not finite'), (['--mesh-angle', 'nan'], 'not finite'),
    (['--mesh-angle=-inf'], 'not finite'), (['--mesh-angle', '7'], 'out of range'),
    (['montecarlo', '--runs', '1000000', '--sample', '1e-5'], 'in one batch'),
    (['montecarlo', '--runs', '600000'], 'in one batch'),
    (['sweep', '--param', 'model.cone.count', '--values', '1,2', '--sample', '1e-7'],
     'samples'),
])
def test_oversized_or_non_finite_requests_are_refused_up_front(capsys, argv, reason):
    err = _one_line_exit(capsys, sim_cli.main(argv))
    assert reason in err


def test_console_scripts_exit_2_on_a_damaged_file(tmp_path, shift_session):
    """The real executables, as a user runs them: one line, exit 2."""
    start, _ = chunk_offsets(shift_session)[0]
    bad = _flip(shift_session, tmp_path / 'bad.mcap', start + 97)
    bindir = Path(sys.executable).parent
    for argv in (['synchro_info', str(bad)], ['synchro_replay', str(bad), '--resimulate'],
                 ['synchro_plot', str(bad), '--out', str(tmp_path / 'o.png')],
                 ['synchro_sim', '--sample', '1e-7']):
        proc = subprocess.run([str(bindir / argv[0]), *argv[1:]], capture_output=True,
                              text=True, timeout=60)
        assert proc.returncode == 2, (argv, proc.stderr)
        assert proc.stderr.count('\n') == 1 and 'Traceback' not in proc.stderr


def test_a_closed_stdout_ends_every_tool_quietly(tmp_path, shift_session):
    """``synchro_info FILE | head -1``: the reader is gone before the output comes."""
    bindir = Path(sys.executable).parent
    for argv in (['synchro_info', str(shift_session)], ['synchro_sim', '--json'],
                 ['synchro_replay', str(shift_session), '--resimulate']):
        proc = subprocess.Popen([str(bindir / argv[0]), *argv[1:]], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        proc.stdout.close()
        err = proc.stderr.read()
        assert proc.wait(timeout=60) == 0, (argv, err)
        assert err == '', (argv, err)


def test_layers_offline_modules_hold_no_cli_code_and_no_cycle():
    import ast
    import synchro_ros
    root = Path(synchro_ros.__file__).parent

    def imports(path):
        tree = ast.parse(path.read_text())
        return {node.module for node in ast.walk(tree)
                if isinstance(node, ast.ImportFrom) and node.module} | {
            f'synchro_ros.cli.{alias.name}' for node in ast.walk(tree)
            if isinstance(node, ast.ImportFrom) and node.module == 'synchro_ros.cli'
            for alias in node.names}
    for path in (root / 'io').glob('*.py'):
        text = path.read_text()
        assert 'argparse' not in text and 'sys.exit' not in text and 'print(' not in text, \
            path.name
        assert not any(m.startswith(('synchro_ros.cli', 'synchro_ros.ros'))
                       for m in imports(path)), path.name
    assert 'synchro_ros.cli.sim' not in imports(root / 'cli' / 'sim_batch.py')
    assert 'synchro_ros.cli.sim_batch' in imports(root / 'cli' / 'sim.py')
    recorder = imports(root / 'ros' / 'session_recorder.py')
    assert not any('record_node' in m or m.startswith('synchro_ros.cli') for m in recorder)
    from synchro_ros.io import cdr, session_reader
    assert session_reader.decode_diagnostic_status is cdr.decode_diagnostic_status
    status = cdr.decode_diagnostic_status(cdr.encode_diagnostic_status(1, 'n', 'm', 'h',
                                                                       [('k', 'v')]))
    assert (status.level, status.name, status.values) == (1, 'n', [('k', 'v')])


def test_synchro_info_stays_light():
    """synchro_info and --recover load neither the model (numba) nor rclpy."""
    code = ('import sys, synchro_ros.cli.info; '
            "print(sorted(m for m in sys.modules if m.startswith(('synchro_ros.model', "
            "'numba', 'rclpy'))))")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == '[]', out.stdout + out.stderr
