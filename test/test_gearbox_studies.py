"""The gearbox studies: the shift map and the shift feel (quick variants)."""

import csv

from synchro_ros.cli import study as study_cli
from synchro_ros.studies import shift_feel, shift_map


def test_shift_map_times_grow_with_speed_for_every_shift():
    result = shift_map.run('passenger_car', quick=True)
    shifts = {r['shift'] for r in result.rows}
    assert {'1-2', '5-6', '6-5', '2-1'} <= shifts and len(shifts) == 10
    for shift in shifts:
        pts = sorted(result.select(shift=shift), key=lambda r: r['vehicle_speed_km_h'])
        done = [r for r in pts if r['outcome'] == 'engaged']
        assert done and done[0] is pts[0], shift
        times = [r['sync_time_s'] for r in done]
        assert times == sorted(times), shift          # more slip to synchronize, longer
        # Only a downshift into 1st fails, and only fast: the input side's drag at
        # idler 1 then holds the ring blocked (it exceeds the index torque).
        failed = [r for r in pts if r['outcome'] != 'engaged']
        assert not failed or (shift == '2-1' and failed[0]['vehicle_speed_km_h'] > 20.0)
        assert all(r['outcome'] == 'sync_timeout' for r in failed)
    # First gear's big step: the slowest upshift at the same vehicle speed is 1-2.
    up = [r for r in result.rows if r['direction'] == 'up']
    assert max(up, key=lambda r: r['sync_time_s'])['shift'] == '1-2'


def test_shift_feel_has_pull_out_and_the_double_bump(tmp_path, capsys):
    result = shift_feel.run('passenger_car')
    labels = [m[2] for m in result.meta['marks']]
    assert labels == ['pull-out', '1st bump: synchronization', '2nd bump: dogs']
    pull, sync, dogs = (m[1] for m in result.meta['marks'])
    assert sync > pull and dogs > pull       # both bumps above the pull-out force
    travel = [m[0] for m in result.meta['marks']]
    assert travel == sorted(travel)          # in the order of the knob's travel
    assert result.rows[-1]['gearbox_phase'] == 'engaged'
    assert study_cli.main(['shift_feel', '--out', str(tmp_path)]) == 0
    with open(tmp_path / 'shift_feel.csv') as stream:
        header = next(csv.reader(stream))
    assert header == shift_feel.COLUMNS and (tmp_path / 'shift_feel.png').stat().st_size > 0
