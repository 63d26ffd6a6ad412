"""Figures of a ``synchro_sim sweep``: report figures against the swept value."""

import math
from typing import Any, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from synchro_ros.errors import ConfigError
from synchro_ros.plotting import pyplot, save_figure

DEFAULT_METRICS = ('sync_time_s', 'shift_time_s', 'second_bump_peak_n',
                   'cone_friction_work_j')


def sweep_series(recs: Sequence[Mapping[str, Any]], key: str, metric: str
                 ) -> Tuple[np.ndarray, np.ndarray]:
    """Return (swept values, metric) of the runs that have a finite ``metric``."""
    xs, ys = [], []
    for rec in recs:
        x, y = rec.get(key), rec.get(metric)
        if isinstance(y, bool) or not isinstance(y, (int, float)) or not math.isfinite(y):
            continue
        xs.append(float(x))
        ys.append(float(y))
    return np.array(xs), np.array(ys)


def draw(recs: Sequence[Mapping[str, Any]], key: str,
         metrics: Optional[Sequence[str]] = None) -> Any:
    """
    Return a figure with one panel per metric against ``key``; clashes marked with x.

    :raises ConfigError: for a metric no run has
    """
    plt = pyplot()
    metrics: List[str] = list(metrics or DEFAULT_METRICS)
    for metric in metrics:
        if not any(metric in rec for rec in recs):
            raise ConfigError(f'--metric {metric!r} is not a report key of these runs')
    cols = 2 if len(metrics) > 1 else 1
    rows = math.ceil(len(metrics) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False)
    for ax, metric in zip(axes.flat, metrics):
        x, y = sweep_series(recs, key, metric)
        ax.plot(x, y, 'o-', ms=4, lw=1)
        clash = [(float(r[key]), float(r[metric])) for r in recs if r.get('clash')
                 and isinstance(r.get(metric), (int, float))]
        if clash:
            ax.plot(*zip(*clash), 'rx', ms=7, label='clash')
            ax.legend(fontsize=7)
        ax.set_xlabel(key)
        ax.set_ylabel(metric)
        ax.grid(True, lw=0.3)
    for ax in list(axes.flat)[len(metrics):]:
        ax.set_visible(False)
    fig.suptitle(f'synchro_sim sweep over {key} ({len(recs)} runs)', fontsize=9)
    fig.tight_layout()
    return fig


def save(recs: Sequence[Mapping[str, Any]], key: str, metrics: Optional[Sequence[str]],
         path: str) -> None:
    """
    Draw the sweep figure and write it to ``path``.

    :raises ConfigError: if matplotlib is missing or the file cannot be written
    """
    save_figure(draw(recs, key, metrics), path)
