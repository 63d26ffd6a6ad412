"""The Foxglove layout generator and ``synchro_info --foxglove-layout NS``."""

import ast
import json
import os
import pathlib

import pytest
from synchro_ros.cli import info
from synchro_ros.io import foxglove_layout
from synchro_ros.io.twin_session import JOINT_NAMES

REPO_ROOT = pathlib.Path(__file__).resolve().parent.parent
SHIPPED = REPO_ROOT / 'foxglove' / 'synchro_twin_layout.json'
TWIN_TOPICS = ('joint_states', 'phase', 'shift_report', 'shift_force')


def _topic_paths(doc):
    for panel in doc['configById'].values():
        for p in panel.get('paths', []):
            yield p['value']
        for key in ('topicPath', 'topicToRender'):
            if key in panel:
                yield panel[key]


def _leaves(node):
    return [node] if isinstance(node, str) else _leaves(node['first']) + _leaves(node['second'])


def test_the_shipped_layout_is_the_generated_root_layout() -> None:
    assert SHIPPED.read_text(encoding='utf-8') == foxglove_layout.dumps(
        foxglove_layout.layout('/'))


@pytest.mark.parametrize('namespace', ['/', '/demo', 'demo', '/fleet/car_7/'])
def test_every_panel_has_a_foxglove_title_and_every_topic_is_in_the_namespace(
        namespace) -> None:
    doc = json.loads(foxglove_layout.dumps(foxglove_layout.layout(namespace)))
    prefix = foxglove_layout.normalize_namespace(namespace)
    for panel in doc['configById'].values():
        assert 'title' not in panel and panel['foxglovePanelTitle']
    paths = list(_topic_paths(doc))
    assert len(paths) == 9
    for path in paths:
        if path == '/diagnostics':      # global; the panel filters on the twin's hardware_id
            continue
        assert path.startswith(prefix + '/'), path
        assert path[len(prefix) + 1:].split('.')[0] in TWIN_TOPICS, path
    diag = doc['configById']['DiagnosticSummary!diagnostics']
    assert diag['topicToRender'] == '/diagnostics'
    assert diag['hardwareIdFilter'] == (f'{prefix}/synchro_twin' if prefix else '')
    values = set(paths)
    sleeve = JOINT_NAMES.index('sleeve')
    assert f'{prefix}/joint_states.position[{sleeve}]' in values
    assert f'{prefix}/joint_states.velocity[{JOINT_NAMES.index("output_shaft")}]' in values
    assert sorted(_leaves(doc['layout'])) == sorted(doc['configById'])


def test_synchro_info_writes_a_layout_for_a_namespace(tmp_path, capsys) -> None:
    out = tmp_path / 'demo.json'
    assert info.main(['--foxglove-layout', '/demo', '--out', str(out)]) == 0
    doc = json.loads(out.read_text(encoding='utf-8'))
    assert doc == foxglove_layout.layout('/demo')
    assert capsys.readouterr().out.strip() == f'wrote {out}'
    assert info.main(['--foxglove-layout', '/demo']) == 0
    assert json.loads(capsys.readouterr().out) == doc


@pytest.mark.parametrize('namespace', ['/9lives', '/a//b', '/a b', '/ä'])
def test_a_bad_namespace_is_one_line_and_exit_2(namespace, capsys) -> None:
    assert info.main(['--foxglove-layout', namespace]) == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('synchro_info: namespace ')


def test_an_unwritable_out_file_is_one_line_and_exit_2(tmp_path, capsys) -> None:
    assert info.main(['--foxglove-layout', '/', '--out', str(tmp_path / 'no' / 'x.json')]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('synchro_info: cannot write ')


def test_foxglove_layout_shows_the_twin_topics():
    doc = json.loads(SHIPPED.read_text(encoding='utf-8'))
    kinds = {key.split('!')[0] for key in doc['configById']}
    assert {'Plot', 'StateTransitions', 'DiagnosticSummary', 'RawMessages'} <= kinds
    topics = {p.split('.')[0] for p in _topic_paths(doc)}
    published = {'/joint_states', '/phase', '/shift_report', '/diagnostics', '/shift_force'}
    assert topics <= published and {'/joint_states', '/phase', '/shift_report',
                                    '/diagnostics'} <= topics
    values = set(_topic_paths(doc))
    # Joint order of docs/interfaces.md: clutch_gear 0, sleeve 2, output_shaft 3.
    assert {'/joint_states.velocity[0]', '/joint_states.velocity[3]',
            '/joint_states.position[2]', '/joint_states.effort[2]', '/phase.data'} <= values

    def leaves(node):
        if isinstance(node, str):
            return [node]
        return leaves(node['first']) + leaves(node['second'])
    assert sorted(leaves(doc['layout'])) == sorted(doc['configById'])


def test_foxglove_layout_is_installed():
    tree = ast.parse((REPO_ROOT / 'setup.py').read_text())
    func = next(n for n in tree.body if isinstance(n, ast.FunctionDef)
                and n.name == '_data_files')
    scope = {}
    exec(compile(ast.Module([func], []), 'setup.py', 'exec'),
         {'glob': __import__('glob').glob, 'PACKAGE_NAME': 'synchro_ros'}, scope)
    cwd = os.getcwd()
    os.chdir(REPO_ROOT)
    try:
        files = dict(scope['_data_files']())
    finally:
        os.chdir(cwd)
    assert 'foxglove/synchro_twin_layout.json' in files['share/synchro_ros/foxglove']
