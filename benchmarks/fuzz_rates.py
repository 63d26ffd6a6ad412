"""
Fuzz defect rates: the share of random shifts that break each invariant of the model.

Draws ``N`` seeded shifts over the typical car and truck ranges and ``N`` with three
parameters redrawn over their full declared range (``test/fuzz_cases.py``), runs them
and prints, per range, the runs accepted (invalid configurations are rejected with a
ConfigError and not counted), and the share of runs with each defect.  A run that did
not end but came to rest (``fuzz_cases.at_rest``: a force too weak for its
configuration) is counted apart, not as a defect; one still moving or changing phase
at the end is ``not_ended``.  A run whose
step cap would need more than 2e7 substeps is counted as ``not_ended`` without being
run (it would not end in useful time).

Run: ``.venv/bin/python benchmarks/fuzz_rates.py [N] [seed]``
"""

import collections
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / 'test'))

from fuzz_cases import (DEFECTS, full_range_case, Outcome, run_case,  # noqa: E402, I100
                        typical_case)
from synchro_ros.errors import ConfigError  # noqa: E402
from synchro_ros.io.config import load_preset  # noqa: E402
from synchro_ros.model.derived import Derived  # noqa: E402


def _too_long(case) -> bool:
    try:
        p = load_preset(case.preset, case.overrides).params
        h = Derived(p).steps_s(case.profile == 'velocity')[0]
    except (ConfigError, ValueError, TypeError):
        return False
    return case.duration_s / h > 2e7


def rates(draw, n: int, seed: int, verbose: bool = False) -> None:
    """Run ``n`` accepted cases of ``draw`` and print the defect shares."""
    rng = np.random.default_rng(seed)
    counts, examples = collections.Counter(), {}
    accepted = rejected = 0
    t0 = time.perf_counter()
    while accepted < n:
        case = draw(rng)
        out = Outcome(frozenset({'not_ended'}), detail='step cap') if _too_long(case) \
            else run_case(case)
        if out.rejected:
            rejected += 1
            continue
        accepted += 1
        counts.update(out.defects)
        if out.defects:
            counts['any'] += 1
        if out.unfinished:
            counts['at_rest'] += 1
            examples.setdefault('at_rest', (case.cli(), out.detail, case.notes))
        for d in out.defects:
            examples.setdefault(d, (case.cli(), out.detail, case.notes))
    wall = time.perf_counter() - t0
    print(f'  {accepted} runs ({rejected} configurations rejected), {wall:.1f} s')
    for d in DEFECTS + ('any',):
        print(f'    {d:18s} {counts[d]:4d}  {100.0 * counts[d] / accepted:5.1f} %')
    print(f'    {"(at rest, no defect)":18s} {counts["at_rest"]:4d}  '
          f'{100.0 * counts["at_rest"] / accepted:5.1f} %')
    if verbose:
        for d, (cli, detail, notes) in examples.items():
            print(f'    e.g. {d}: {cli} [{", ".join(notes)}] -> {detail}')


def main() -> None:
    """Print the defect rates over the typical and the full ranges."""
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 300
    seed = int(sys.argv[2]) if len(sys.argv) > 2 else 1
    verbose = '-v' in sys.argv
    print(f'typical ranges (seed {seed}):')
    rates(typical_case, n, seed, verbose)
    print(f'full ranges, 3 parameters redrawn (seed {seed}):')
    rates(full_range_case, n, seed + 1000, verbose)


if __name__ == '__main__':
    main()
