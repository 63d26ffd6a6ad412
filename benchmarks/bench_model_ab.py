"""
The model's speed against another commit: one default shift, interleaved rounds.

Unpacks ``REV``'s package (``git archive``) into a temporary directory and times, in
alternating fresh processes (each tree first on ``sys.path``, its own numba cache), one
default shift of each preset (the preset's knob force, step profile, 1 ms samples, no
settling) at the mesh angle 0.05 rad (``bench_model.py``'s shift) and averaged over 8
mesh angles across the dog pitch (a shift's dog contact, and so its cost, depends on
where the sleeve teeth meet the gaps). The trees take turns going first (A B, B A, ...).
Prints the medians over the rounds of each process's median of ``--runs`` shifts and the
median and range of the rounds' ratios this tree / ``REV``, with the load.

Run: ``.venv/bin/python benchmarks/bench_model_ab.py REV [--rounds 8] [--runs 40]``
(the first round of a tree compiles its kernel, 20 s to 2 min, not timed).
"""

import argparse
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]
PRESETS = ('passenger_car', 'heavy_truck')
ANGLES = ('0.05', 'pitch')

_TIMER = """
import math, statistics, sys, time
sys.path.insert(0, sys.argv[1])
from synchro_ros.io.config import load_preset
from synchro_ros.model import simulate, StepProfile
runs, out = int(sys.argv[2]), []
for name in {presets!r}:
    pr = load_preset(name)
    prof, pitch = StepProfile(pr.knob_force_n), 2 * math.pi / pr.params.gear.dog_teeth
    for which in {angles!r}:
        angles = [float(which)] if which != 'pitch' else [pitch * (k + 0.5) / 8 for k in range(8)]
        for a in angles:
            simulate(pr.params, prof, pr.initial, a, settle_s=0.0)
        walls = []
        for _ in range(runs):
            t0 = time.perf_counter()
            for a in angles:
                simulate(pr.params, prof, pr.initial, a, settle_s=0.0)
            walls.append((time.perf_counter() - t0) / len(angles))
        out.append(statistics.median(walls))
print(' '.join(repr(w) for w in out))
""".format(presets=PRESETS, angles=ANGLES)


def time_tree(root: pathlib.Path, runs: int) -> list:
    """Return the median wall time [s] of each (preset, angle) case in a fresh process."""
    done = subprocess.run([sys.executable, '-c', _TIMER, str(root), str(runs)], check=True,
                          capture_output=True, text=True, cwd=root)
    return [float(w) for w in done.stdout.split()]


def main() -> None:
    """Unpack REV, interleave the two trees, print medians and ratios."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('rev', help='the commit to compare against (e.g. 20908f5)')
    ap.add_argument('--rounds', type=int, default=8)
    ap.add_argument('--runs', type=int, default=40)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        other = pathlib.Path(tmp)
        archive = subprocess.run(['git', 'archive', args.rev, 'synchro_ros', 'config'],
                                 cwd=ROOT, check=True, capture_output=True).stdout
        subprocess.run(['tar', '-x', '-C', str(other)], input=archive, check=True)
        trees = {'this tree': ROOT, args.rev: other}
        for root in trees.values():
            time_tree(root, 1)   # compile or load the kernel, not timed
        load = os.getloadavg()
        walls = {name: [] for name in trees}
        for i in range(args.rounds):
            # A, B, B, A, ...: the tree that runs first in a round gets no advantage.
            for name, root in (list(trees.items()) if i % 2 == 0 else reversed(trees.items())):
                walls[name].append(time_tree(root, args.runs))
    load = f'{load[0]:.2f} .. {os.getloadavg()[0]:.2f}'
    print(f'one default shift, {args.rounds} interleaved rounds x {args.runs} shifts, '
          f'load {load} on {os.cpu_count()} cores')
    cases = [(p, a) for p in PRESETS for a in ANGLES]
    medians = {name: [statistics.median(r[i] for r in rows) for i in range(len(cases))]
               for name, rows in walls.items()}
    print(f'{"case":44s}' + ''.join(f'{name:>14s}' for name in trees)
          + '   ratio (of each round: median, range)')
    for i, (preset, angle) in enumerate(cases):
        this, that = medians['this tree'][i], medians[args.rev][i]
        ratios = [a[i] / b[i] for a, b in zip(walls['this tree'], walls[args.rev])]
        label = f'{preset}, mesh angle {angle if angle != "pitch" else "8 over the pitch"}'
        print(f'{label:44s}{1e3 * this:11.3f} ms{1e3 * that:11.3f} ms   '
              f'{statistics.median(ratios):.2f} ({min(ratios):.2f}-{max(ratios):.2f})')


if __name__ == '__main__':
    main()
