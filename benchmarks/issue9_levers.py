"""Issue 9 levers: the served motion per label with the run-time guards off and on, and training ablations.

    # the shipped model, guards off (bare network) and on, 10 s and 60 s:
    nice -n 10 .venv/bin/python benchmarks/issue9_levers.py measure --seconds 10 60
    # reduced training ablations (each lever alone on the default recipe, REDUCED_STEPS steps), then measure:
    nice -n 10 .venv/bin/python benchmarks/issue9_levers.py train --runs /tmp/issue9_runs --jobs 2
    nice -n 10 .venv/bin/python benchmarks/issue9_levers.py measure --runs /tmp/issue9_runs --seconds 10

Served path: the ROS-free Synthesizer (what the node runs), simulated clock,
no input; each label from its own stored seed window ("own"), and after a
switch from walk (from run for walk itself) one horizon in ("switch"). The
quantities are issue 9's, measured over the last half of the roll-out against
the label's real train frames (the model's motion-matching database):
nearest-pose distance (root-relative in the ground plane, hip axis turned to one
heading; median of the per-frame mean joint distance), speed ratio (mean limb
speed relative to the joint mean, generated / real), pelvis-height ratio
(median generated / median real), seam step ratio (median over horizon seams of
the step into a horizon / the mean real frame step). A quick probe until the
realism evaluation of ``motion-synth evaluate`` replaces it.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import torch

from motion_synth_node.checkpoint import load_predictor
from motion_synth_node.motion_matching import limb_speed
from motion_synth_node.synthesizer import Synthesizer

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
DEFAULT_CONFIG = REPO / 'config' / 'train' / 'attention_wgan_gp.yaml'
REDUCED_STEPS = 300
REDUCED = [f'training.steps={REDUCED_STEPS}', 'training.warmup_steps=200',
           'loss.reconstruction_decay_steps=50',
           'training.sample_every=0', 'training.checkpoint_every=300', 'training.num_threads=1']
#: one row per lever: name -> --set overrides on top of the reduced default recipe
VARIANTS = {
    'baseline': [],
    'B_seam_velocity': ['loss.blend_form=velocity'],
    'C_control_swap': ['training.control_swap_fraction=0.25'],
    'C_transitions': ['training.transition_fraction=0.25'],
    'D_long_rollout': [f'data={REPO / "config" / "data" / "pybullet_long.yaml"}',
                       'training.rollout_windows=3',
                       'training.critic_long=true'],
    'E_augment': [f'data={REPO / "config" / "data" / "pybullet_augment.yaml"}', 'training.body_scale=0.15'],
}
THRESHOLDS = {'pose_mm': (None, 60.0), 'speed_ratio': (0.8, 1.2), 'height_ratio': (0.9, 1.1),
              'seam_ratio': (0.8, 1.2)}


def served(predictor, label: str, start_label: str, seconds: float, guards: bool, random_seed: int = 0):
    """Return (horizons (S, H, J, 3), synthesizer): ``seconds`` of ``label``, started on ``start_label``."""
    synth = Synthesizer(predictor, default_label=start_label, random_seed=random_seed, motion_matching=guards,
                        clock=lambda: 0.0)
    count = int(np.ceil(seconds * predictor.fps / synth.horizon_frames))
    if start_label != label:
        synth.next_horizon(now=0.0)
        synth.set_label(label)
    return np.stack([synth.next_horizon(now=0.0).frames[0] for _ in range(count)]), synth


def realism(db, label: str, horizons: np.ndarray) -> dict:
    """Issue 9's quantities of horizons (S, H, J, 3) of ``label`` against the database's real frames."""
    real = db.real_frames(label)
    real_steps = np.linalg.norm(db.frames[real] - db.frames[real - 1], axis=-1).mean()
    real_speed = np.mean([limb_speed(db.frames[[index - 1, index]], db.fps) for index in real])
    motion = np.concatenate(horizons)
    half = motion[len(motion) // 2:]
    seams = [np.linalg.norm(horizons[i + 1][0] - horizons[i][-1], axis=-1).mean() / real_steps
             for i in range(len(horizons) - 1)]
    return {'pose_mm': round(1000 * float(np.median(db.pose_distance(label, half))), 1),
            'speed_ratio': round(limb_speed(half, db.fps) / real_speed, 3),
            'height_ratio': round(float(np.median(half[:, 0, 2]) / db.pelvis_height[label]), 3),
            'seam_ratio': round(float(np.median(seams)), 3)}


def passes(row: dict) -> bool:
    """Whether a row meets every issue 9 threshold."""
    return all((low is None or row[key] >= low) and (high is None or row[key] <= high)
               for key, (low, high) in THRESHOLDS.items())


def measure_model(path, seconds: float, guards: bool) -> dict:
    """Per label and start (own / switch): the quantities, plus summary counts."""
    predictor = load_predictor(path)
    db = predictor.motion_db
    rows = {}
    for mode in ('own', 'switch'):
        for label in predictor.label_names:
            start = label if mode == 'own' else ('walk' if label != 'walk' else 'run')
            horizons, synth = served(predictor, label, start, seconds, guards)
            row = realism(db, label, horizons)
            row['anchors'] = synth.anchor_counts()
            rows[f'{mode}/{label}'] = row
    summary = {key: round(float(np.median([row[key] for row in rows.values()])), 3) for key in THRESHOLDS}
    summary['rows_passing'] = f'{sum(passes(row) for row in rows.values())}/{len(rows)}'
    extra = predictor.metadata.get('extra', {}).get('eval', {})
    summary.update({key: round(extra[key], 1) for key in ('test_mm_first_frame', 'test_mm_mean',
                                                            'test_mm_last_frame') if key in extra})
    return {'summary': summary, 'rows': rows}


def train(runs: Path, jobs: int, names):
    """Train every variant (reduced) into ``runs/<name>``; skip finished ones."""
    def one(name):
        out = runs / name
        if (out / 'model.safetensors').is_file():
            return name, 'reused', 0.0
        sets = [part for item in [*REDUCED, *VARIANTS[name]] for part in ('--set', item)]
        start = time.time()
        log = (runs / f'{name}.log').open('w')
        subprocess.run(['nice', '-n', '10', sys.executable, '-m', 'motion_synth_node.cli', 'train',
                        str(DEFAULT_CONFIG), '--out', str(out), '--no-progress', *sets],
                       check=True, stdout=log, stderr=subprocess.STDOUT)
        return name, 'trained', round(time.time() - start, 1)

    runs.mkdir(parents=True, exist_ok=True)
    with ThreadPoolExecutor(jobs) as pool:
        for name, status, wall in pool.map(one, names):
            print(f'{name}: {status} {wall} s', flush=True)
            (runs / f'{name}.wall_s').write_text(str(wall))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('command', choices=['train', 'measure'])
    parser.add_argument('--runs', type=Path, help='folder of the reduced training runs (default: measure the '
                                                  'shipped model only)')
    parser.add_argument('--variants', nargs='*', default=list(VARIANTS))
    parser.add_argument('--jobs', type=int, default=2)
    parser.add_argument('--seconds', type=float, nargs='*', default=[10.0])
    parser.add_argument('--out', type=Path)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    if args.command == 'train':
        train(args.runs, args.jobs, args.variants)
        return 0
    models = {'shipped': None} if args.runs is None else {
        name: args.runs / name / 'model.safetensors' for name in args.variants}
    result = {'command': ' '.join(['benchmarks/issue9_levers.py', *(argv or sys.argv[1:])]),
              'machine': 'shared 2-core machine, other helpers training at the same time (loaded)',
              'reduced_training': None if args.runs is None else {
                  'steps': REDUCED_STEPS, 'overrides': REDUCED, 'variants': {name: VARIANTS[name]
                                                                             for name in args.variants},
                  'wall_s': {name: float((args.runs / f'{name}.wall_s').read_text())
                             for name in args.variants if (args.runs / f'{name}.wall_s').is_file()}},
              'models': {}}
    for name, path in models.items():
        for seconds in args.seconds:
            for guards in (False, True):
                key = f'{name}/{seconds:g}s/guards_{"on" if guards else "off"}'
                result['models'][key] = measure_model(path, seconds, guards)
                print(key, json.dumps(result['models'][key]['summary']), flush=True)
    out = args.out or HERE / ('issue9_guards.json' if args.runs is None else 'issue9_levers.json')
    out.write_text(json.dumps(result, indent=1) + '\n')
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
