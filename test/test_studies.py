"""The four studies (quick variants): physics of their points and the figures' data."""

import csv
import math

import numpy as np
import pytest
from synchro_ros.cli import study as study_cli
from synchro_ros.model import MESH_SITUATIONS
from synchro_ros.plotting import pyplot
from synchro_ros.studies import design_map, friction_work, second_bump, timing


@pytest.fixture(scope='module')
def results():
    return {m.NAME: m.run('passenger_car', quick=True)
            for m in (timing, second_bump, design_map, friction_work)}


def _close(fig):
    pyplot().close(fig)


def test_cli_writes_png_and_csv(tmp_path, capsys):
    assert study_cli.main(['friction_work', '--out', str(tmp_path / 'o'), '--quick']) == 0
    out = capsys.readouterr().out.split()
    png, table = tmp_path / 'o' / 'friction_work.png', tmp_path / 'o' / 'friction_work.csv'
    assert out == [str(png), str(table)]
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 20_000
    rows = list(csv.DictReader(table.open()))
    assert len(rows) == 6 and rows[0].keys() == set(friction_work.COLUMNS)


@pytest.mark.parametrize('args,needle', [
    (['nope'], "invalid choice: 'nope'"),
    (['timing', '--preset', 'tractor'], "preset 'tractor'"),
    (['timing', '--dpi', '5'], '--dpi 5 is out of range'),
])
def test_cli_bad_input(args, needle, capsys):
    try:
        rc = study_cli.main(args)
    except SystemExit as stop:
        rc = stop.code
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and needle in err[0], err


def test_timing_follows_the_closed_form(results):
    res = results['timing']
    ideal = res.select(variant='ideal')
    assert ideal and all(r['status'] == 'engaged' for r in res.rows)
    for row in ideal:
        assert row['sync_time_s'] == pytest.approx(row['closed_form_sync_time_s'], rel=0.01)
    # The preset's drag helps this upshift: synchronization is faster than the ideal.
    for panel in ('delta_omega', 'inertia', 'force'):
        model = {r['x']: r['sync_time_s'] for r in res.select(panel=panel, variant='model')}
        for r in res.select(panel=panel, variant='ideal'):
            assert model[r['x']] < r['sync_time_s']
    fig = timing.draw(res)
    axes = fig.axes
    assert [ax.get_xlabel() for ax in axes] == [label for _, label in timing.PANELS]
    assert all(ax.get_ylabel() == 'time [ms]' for ax in axes)
    lines = {line.get_label(): line for line in axes[2].get_lines()}
    rows = res.select(panel='force', variant='ideal')
    np.testing.assert_allclose(lines['sync time, no drag'].get_xdata(), [r['x'] for r in rows])
    np.testing.assert_allclose(lines['sync time, no drag'].get_ydata(),
                               [r['sync_time_s'] * 1e3 for r in rows])
    x, y = lines['closed form t_s'].get_xdata(), lines['closed form t_s'].get_ydata()
    assert np.all(np.diff(y) < 0)                       # t_s falls as 1/F
    np.testing.assert_allclose(x * y, x[0] * y[0], rtol=1e-9)
    _close(fig)


def test_second_bump_situations_and_montecarlo(results):
    res = results['second_bump']
    sweep = res.select(source='sweep')
    assert {r['mesh_situation'] for r in sweep} == set(MESH_SITUATIONS)
    by = {s: [r['second_bump_ratio'] for r in sweep if r['mesh_situation'] == s]
          for s in MESH_SITUATIONS}
    # The gear meets the dogs about 6 rad/s slower than the hub (the cone cannot hold it
    # after unblocking), so even the straight mesh touches a chamfer; a chamfer that
    # turns the gear forward takes that slip out too and peaks above one turning it back.
    assert min(by['flank_forward']) > max(by['flank_backward'])
    assert max(by['straight']) > 1.0
    for row in sweep:
        assert row['second_bump_ratio'] == pytest.approx(
            row['second_bump_peak_n'] / row['sync_force_n'])
    again = second_bump.run('passenger_car', quick=True)
    assert again.select(source='montecarlo') == res.select(source='montecarlo')
    mc = res.select(source='montecarlo')
    assert len(mc) == second_bump.QUICK_MC_RUNS
    assert len({r['mesh_angle_rad'] for r in mc}) == len(mc)
    fig = second_bump.draw(res)
    axes = fig.axes
    assert axes[0].get_xlabel() == 'mesh angle / dog pitch'
    assert axes[1].get_ylabel() == 'peak / synchronization force'
    assert axes[2].get_ylabel() == 'runs'
    points = {line.get_label(): line for line in axes[0].get_lines()}
    fwd = [r for r in sweep if r['mesh_situation'] == 'flank_forward']
    np.testing.assert_allclose(points['flank forward'].get_ydata(),
                               [r['second_bump_peak_n'] for r in fwd])
    heights = sum(p.get_height() for p in axes[2].patches)
    assert heights == len([r for r in mc if r['second_bump_ratio'] is not None])
    _close(fig)


def test_design_map_clash_zone_matches_simulation(results):
    res = results['design_map']
    sims = res.select(source='simulation')
    assert any(r['clash'] for r in sims) and not all(r['clash'] for r in sims)
    for row in sims:
        if abs(row['blocking_margin'] - 1.0) > 0.05:
            assert row['clash'] == (row['blocking_margin'] < 1.0), row
    grid = res.meta['grid']['margin']
    assert np.all(np.diff(grid, axis=1) > 0)       # more cone friction, more margin
    assert np.all(np.diff(grid, axis=0) > 0)       # blunter chamfer, more margin
    fig = design_map.draw(res)
    ax = fig.axes[0]
    assert ax.get_xlabel() == 'cone friction coefficient μ_c'
    assert ax.get_ylabel() == 'ring pointing angle 2δ [deg]'
    lines = {line.get_label(): line for line in ax.get_lines()}
    clash = [r for r in sims if r['clash']]
    np.testing.assert_allclose(lines['simulated: clash'].get_xdata(),
                               [r['cone_friction_coefficient'] for r in clash])
    _close(fig)


def test_friction_work_physics(results):
    res = results['friction_work']
    assert all(r['status'] == 'engaged' for r in res.rows)
    for row in res.rows:
        # Drag takes part of the kinetic energy on this upshift: within 10 % of J*dw^2/2.
        assert row['cone_friction_work_j'] == pytest.approx(row['closed_form_work_j'],
                                                            rel=0.10)
    forces = res.meta['forces']
    for dw in {r['delta_omega0_rad_s'] for r in res.rows}:
        works = [res.select(knob_force_n=f, delta_omega0_rad_s=dw)[0] for f in forces]
        assert works[0]['cone_friction_work_j'] == pytest.approx(
            works[-1]['cone_friction_work_j'], rel=0.05)
        assert works[0]['sync_time_s'] > works[-1]['sync_time_s']
    for f in forces:
        rise = [r['ring_temperature_rise_k'] for r in res.select(knob_force_n=f)]
        assert rise == sorted(rise) and rise[0] > 0
    fig = friction_work.draw(res)
    assert [ax.get_ylabel() for ax in fig.axes] == [label for _, label in friction_work.PANELS]
    line = fig.axes[2].get_lines()[0]
    rows = res.select(knob_force_n=forces[0])
    np.testing.assert_allclose(line.get_ydata(), [r['ring_temperature_rise_k'] for r in rows])
    assert math.isclose(line.get_xdata()[0], rows[0]['delta_omega0_rad_s'])
    _close(fig)


def test_help_of_the_executables():
    import subprocess
    import sys
    for module, needle in (('synchro_ros.cli.study', 'synchro_study'),
                           ('synchro_ros.cli.plot', 'synchro_plot')):
        out = subprocess.run([sys.executable, '-m', module, '--help'], capture_output=True,
                             text=True, timeout=60)
        assert out.returncode == 0 and needle in out.stdout, out.stderr
