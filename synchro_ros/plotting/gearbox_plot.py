"""Figures of gearbox runs: a shift sequence over time, the shift map, the shift feel."""

from typing import Any, Mapping, Sequence

from synchro_ros.plotting import pyplot, save_figure

_PHASE_COLOURS = {'engaged': '#ffffff', 'pull_out': '#fde2c8', 'crossing': '#fff3c4',
                  'neutral': '#e4f1dc', 'engaging': '#dde8f3', 'clash': '#f6c6c6'}


def draw_sequence(series: Mapping[str, Sequence[Any]], title: str = '') -> Any:
    """Return a figure of speeds, rail and selector, knob forces and clutch against time."""
    plt = pyplot()
    t = series['time_s']
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    panels = (
        ('speed [rad/s]', (('input_speed_rad_s', 'input shaft'),
                           ('engine_speed_rad_s', 'engine'),
                           ('output_speed_rad_s', 'output'))),
        ('position [mm]', (('rail_position_m', 'rail (+ odd gears)'),
                           ('selector_position_m', 'selector'))),
        ('knob force [N]', (('shift_force_n', 'shift axis'), ('select_force_n', 'select axis'))),
        ('clutch [-]', (('clutch', 'clutch (1 closed)'),)),
    )
    for ax, (label, lines) in zip(axes, panels):
        _shade(ax, t, series['phase'])
        for key, name in lines:
            scale = 1e3 if key.endswith('_m') else 1.0
            ax.plot(t, [v * scale for v in series[key]], label=name, lw=1.2)
        ax.set_ylabel(label)
        ax.legend(loc='upper right', fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel('time [s]')
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    return fig


def _shade(ax: Any, t: Sequence[float], phases: Sequence[str]) -> None:
    start = 0
    for k in range(1, len(t) + 1):
        if k == len(t) or phases[k] != phases[start]:
            colour = _PHASE_COLOURS.get(phases[start], '#ffffff')
            if colour != '#ffffff':
                ax.axvspan(t[start], t[k - 1], color=colour, lw=0)
            start = k


def save(run: Any, path: str, title: str = '') -> None:
    """Draw ``run`` (a ``GearboxRun`` with series) to ``path``."""
    save_figure(draw_sequence(run.series, title), path)


def draw_shift_map(rows: Sequence[Mapping[str, Any]], title: str = '') -> Any:
    """Return the shift map: sync and shift time of every shift against vehicle speed."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), sharex=True)

    def order(shift: str) -> tuple:
        a, b = (int(g) for g in shift.split('-'))
        return a > b, shift     # upshifts first

    shifts = sorted({r['shift'] for r in rows}, key=order)
    for shift in shifts:
        pts = [r for r in rows if r['shift'] == shift and r['sync_time_s'] is not None]
        style = '-o' if int(shift.split('-')[0]) < int(shift.split('-')[1]) else '--s'
        for ax, key in zip(axes, ('sync_time_s', 'total_shift_time_s')):
            ax.plot([r['vehicle_speed_km_h'] for r in pts], [r[key] * 1e3 for r in pts],
                    style, ms=3, label=shift)
    for ax, label in zip(axes, ('synchronization time [ms]', 'total shift time [ms]')):
        ax.set_xlabel('vehicle speed [km/h]')
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7, ncol=2, title='shift (solid up, dashed down)')
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def draw_shift_feel(travel_mm: Sequence[float], force_n: Sequence[float], title: str = '',
                    marks: Sequence[tuple] = ()) -> Any:
    """Return the shift-feel curve: knob force against knob travel (Kim et al.)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.plot(travel_mm, force_n, lw=1.2)
    for x, y, text in marks:
        ax.annotate(text, (x, y), textcoords='offset points', xytext=(5, 8), fontsize=8)
        ax.plot([x], [y], 'o', ms=4, color='C3')
    ax.set_xlabel('knob travel along the shift axis [mm]')
    ax.set_ylabel('knob force [N]')
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return fig
