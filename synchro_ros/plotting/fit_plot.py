"""The figure of ``synchro_fit --plot``: measured traces against the model before and after."""

from typing import Any, List, Mapping

from synchro_ros.plotting import pyplot, save_figure

ROWS = (('gear_speed', 'clutch gear speed [rad/s]', 1.0),
        ('gear_torque', 'cone torque [N m]', 1.0),
        ('sleeve_position', 'sleeve position [mm]', 1e3))
MAX_SHIFTS = 4


def save(traces: List[Mapping[str, Any]], title: str, path: str) -> None:
    """
    Draw up to :data:`MAX_SHIFTS` shifts, one column each, and write the PNG.

    :param traces: per shift ``t``, ``measured``, ``before`` and ``after`` traces.
    :param title: the figure title (the estimates).
    :param path: the PNG file.
    :raises OutputError: if the file cannot be written
    """
    plt = pyplot()
    shown = traces[:MAX_SHIFTS]
    rows = [r for r in ROWS if r[0] in shown[0]['measured']]
    fig, axes = plt.subplots(len(rows), len(shown), figsize=(3.6 * len(shown) + 1.0,
                                                             2.4 * len(rows) + 0.8),
                             squeeze=False, sharex='col')
    for col, shift in enumerate(shown):
        t_ms = shift['t'] * 1e3
        for row, (name, label, scale) in enumerate(rows):
            ax = axes[row][col]
            ax.plot(t_ms, shift['measured'][name] * scale, '.', ms=2.5, color='0.45',
                    label='measured')
            ax.plot(t_ms, shift['before'][name] * scale, '--', lw=1.0, color='tab:orange',
                    label='model before')
            ax.plot(t_ms, shift['after'][name] * scale, '-', lw=1.3, color='tab:blue',
                    label='fitted')
            if col == 0:
                ax.set_ylabel(label)
            if row == 0:
                ax.set_title(f'shift {col + 1}', fontsize=9)
            ax.grid(alpha=0.3)
        axes[-1][col].set_xlabel('time in window [ms]')
    axes[0][0].legend(fontsize=7, loc='best')
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)
