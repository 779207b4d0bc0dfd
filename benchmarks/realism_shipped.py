"""Issue 9's target table for a model through the served path (Synthesizer), and the issue's first numbers.

    nice -n 10 .venv/bin/python benchmarks/realism_shipped.py \
        [--checkpoint default] [--synthesizer KEY=VALUE ...] [--variant NAME:KEY=VALUE ...] \
        [--set realism.KEY=VALUE ...] [--recognizer PATH] [--out benchmarks/realism_shipped]

Runs the realism evaluation of ``motion-synth evaluate`` (``evaluation/realism.py``, definitions in
docs/evaluation.md) with ``config/eval/default.yaml`` on ``config/data/pybullet.yaml``: every label from
its own stored seed and after switches (from walk, run, punch, dance_a; 2 s lead-in), 10 s and 60 s
rollouts of ``Synthesizer.next_horizon``. ``--synthesizer`` sets Synthesizer keyword options of the served
rows (a run-time guard on), ``--variant`` adds rows under other options (the guard off). Beside the
model, the same table for real training motion replayed through the same Synthesizer (what real motion
scores) and the issue's first measurement redone (own seed and switch from walk at once, 10 s).
Prints the pass/fail table and writes OUT.json and OUT.md.
"""
from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import torch

from motion_synth_node.config_file import parse_named_overrides, parse_override
from motion_synth_node.data import load_clips
from motion_synth_node.evaluation import evaluate as ev
from motion_synth_node.evaluation import realism
from motion_synth_node.evaluation.cli import load_eval_config, obtain_recognizer
from motion_synth_node.evaluation.realism_report import label_table
from motion_synth_node.synthesizer import load_synthesis_predictor

REPO = Path(__file__).resolve().parents[1]
SEAM_TARGET = realism.DEFAULT_TARGETS['seam_ratio']
#: the issue's first measurement (shipped model, predictor API, 10 s, switch from the walk seed at once)
ISSUE_BASELINE = {'own_median_mm': 123, 'own_ok': 9, 'switch_median_mm': 267, 'switch_ok': 0,
                  'run_pelvis_own': 0.47, 'run_pelvis_switch': 0.17, 'walk_speed_own': 0.45}


def _options(items, example):
    parsed = (parse_override(item, example=example) for item in items)
    return {'.'.join(keys): value for keys, value in parsed}


def _rows_summary(rows, condition, seconds):
    chosen = [r for r in rows if r['condition'] == condition and r['seconds'] == seconds]
    if not chosen:
        return None
    return {'rows': len(chosen), 'pass': int(sum(r['pass'] for r in chosen)),
            'pose_mm_median': float(np.median([r['pose_mm'] for r in chosen])),
            'issue_ok': int(sum(r['pose_mm'] <= 150 and 0.6 <= r['speed_ratio'] <= 1.5 for r in chosen)),
            'failing': {q: int(sum(not realism.passes(r, {q: b}) for r in chosen))
                        for q, b in realism.DEFAULT_TARGETS.items()},
            # seam misses where the motion still flows through the seam (continuity 0.8-1.2: the seams
            # sit on slow or fast phases of the motion, not a stop or a jump at the seam itself)
            'seam_fail_flowing': int(sum(not realism.passes(r, {'seam_ratio': SEAM_TARGET})
                                         and realism.passes(r, {'seam_continuity': SEAM_TARGET})
                                         for r in chosen)),
            'seam_continuity_median': float(np.nanmedian([np.nan if r.get('seam_continuity') is None
                                                          else r['seam_continuity'] for r in chosen]))}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--checkpoint', default='default', help="'default', 'zero_velocity' or a path")
    parser.add_argument('--synthesizer', action='append', default=[], metavar='KEY=VALUE',
                        help='Synthesizer option of the served rows (VALUE as YAML; repeatable)')
    parser.add_argument('--variant', action='append', default=[], metavar='NAME:KEY=VALUE',
                        help='extra rows NAME with this Synthesizer option (repeatable)')
    parser.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                        help='realism config key, e.g. seconds=[10] or switch_from=all')
    parser.add_argument('--recognizer', default=str(REPO / 'out' / 'realism_recognizer.safetensors'),
                        help='recogniser file (trained on the real training windows if missing)')
    parser.add_argument('--no-replay', action='store_true', help='skip the real-motion replay rows')
    parser.add_argument('--out', default=str(REPO / 'benchmarks' / 'realism_shipped'))
    args = parser.parse_args()
    torch.set_num_threads(1)
    started = time.perf_counter()

    variants = parse_named_overrides(args.variant, 'bare:motion_matching=false')
    block = {'synthesizer_options': _options(args.synthesizer, 'guard=true'), 'variants': variants,
             **_options(args.set, 'seconds=[10]')}
    config = load_eval_config(REPO / 'config/eval/default.yaml')
    config.realism = {**config.realism, **block}
    realism_config = config.realism_config()
    data = ev.load_eval_data(config, data_config=str(REPO / 'config/data/pybullet.yaml'))
    recognizer_path = Path(args.recognizer)
    recognizer_path.parent.mkdir(parents=True, exist_ok=True)
    recognizer = obtain_recognizer(recognizer_path, data, config, progress=False)
    references = ev.build_references(data, recognizer, config)
    reference = references.realism
    predictor = load_synthesis_predictor('' if args.checkpoint == 'default' else args.checkpoint)
    seeds = {data.label_names[k]: data.reference_windows[data.reference_indices(k)[0], :data.seed_frames]
             for k in np.unique(data.reference_labels)}

    timings = {}
    start = time.perf_counter()
    results = realism.evaluate_realism(predictor, reference, recognizer, realism_config, random_seed=6,
                                       fallback_seeds=seeds)
    timings['model_s'] = time.perf_counter() - start
    replay = None
    if not args.no_replay:
        from motion_synth_node.data.config import load_data_config, window_frames
        data_config = load_data_config(str(REPO / 'config/data/pybullet.yaml'))
        held = {take for takes in data_config['split']['held_out_takes'].values() for take in takes}
        clips = [clip for clip in load_clips(['pybullet']) if clip.take not in held]   # training takes only
        replayed = realism.ReplayPredictor(clips, fps=data.fps, seed_frames=data.seed_frames,
                                           future_frames=data.step_frames,
                                           min_frames=window_frames(data_config) if data_config['pad_short']
                                           else 0)
        start = time.perf_counter()
        replay = realism.evaluate_realism(replayed, reference, recognizer, realism_config, random_seed=6)
        timings['replay_s'] = time.perf_counter() - start
    # the issue's first measurement: 10 s, switch from the walk seed window at once (no lead-in)
    issue_config = realism.RealismConfig.from_dict({**config.realism, 'seconds': [10],
                                                    'switch_from': ['walk'],
                                                    'switch_lead_s': 0.0, 'switch_seconds': None,
                                                    'matrix_seconds': [],
                                                    'variants': {}})
    start = time.perf_counter()
    issue_rows = realism.evaluate_realism(predictor, reference, recognizer, issue_config, random_seed=6,
                                          fallback_seeds=seeds)['served']
    timings['issue_reproduction_s'] = time.perf_counter() - start
    by = {(r['condition'], r['label']): r for r in issue_rows}
    reproduction = {
        'own_median_mm': float(np.median([r['pose_mm'] for r in issue_rows
                                          if r['condition'] == realism.OWN])),
        'own_ok': int(sum(r['pose_mm'] <= 150 and 0.6 <= r['speed_ratio'] <= 1.5
                          for r in issue_rows if r['condition'] == realism.OWN)),
        'switch_median_mm': float(np.median([r['pose_mm'] for r in issue_rows
                                             if r['condition'] == realism.SWITCH])),
        'switch_ok': int(sum(r['pose_mm'] <= 150 and 0.6 <= r['speed_ratio'] <= 1.5
                             for r in issue_rows if r['condition'] == realism.SWITCH)),
        'run_pelvis_own': by[(realism.OWN, 'run')]['pelvis_ratio'],
        'run_pelvis_switch': by[(realism.SWITCH, 'run')]['pelvis_ratio'],
        'walk_speed_own': by[(realism.OWN, 'walk')]['speed_ratio'],
        'seam_median': float(np.median([r['seam_ratio'] for r in issue_rows])),
    }
    timings['total_s'] = time.perf_counter() - started

    command = 'nice -n 10 .venv/bin/python benchmarks/realism_shipped.py ' + ' '.join(
        shlex.quote(a) for a in sys.argv[1:])
    summary = {name: {f'{c}@{s:g}s': _rows_summary(rows, c, s) for c in (realism.OWN, realism.SWITCH)
                      for s in realism_config.lengths(c)} for name, rows in results.items()}
    document = {'command': command, 'checkpoint': args.checkpoint, 'realism_config': vars(realism_config),
                'machine': 'shared 2-core CPU, 1 torch thread, under nice -n 10 beside other jobs '
                           f'(load average {Path("/proc/loadavg").read_text().split()[0]} at the end)',
                'created': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime()), 'timings_s': timings,
                'summary': summary, 'issue_baseline': ISSUE_BASELINE, 'issue_reproduction': reproduction,
                'real_against_real': reference.rows, 'rows': results,
                'replay_rows': replay, 'replay_summary': None if replay is None else {
                    f'{c}@{s:g}s': _rows_summary(replay['served'], c, s)
                    for c in (realism.OWN, realism.SWITCH) for s in realism_config.lengths(c)}}
    out = Path(args.out)
    out.with_suffix('.json').write_text(json.dumps(ev._finite(document), indent=1))
    lines = [f'# Realism of the served path: {args.checkpoint}', '', f'`{command}`', '',
             f'{document["created"]}, {document["machine"]}; took {timings["total_s"]:.0f} s '
             f'(model {timings["model_s"]:.0f} s). Definitions: docs/evaluation.md; targets: '
             'pose <= 60 mm, speed 0.8-1.2, pelvis 0.9-1.1, seam 0.8-1.2, recogniser >= 0.9 of real.', '',
             '## Targets met (rows passing every target / rows; rows failing each target)', '',
             'Seam misses flowing through: rows missing the seam target whose seam continuity (the seam '
             'step against the steps just before and after it; docs/evaluation.md) is in 0.8-1.2: the '
             'seams fall on slow or fast phases of the motion, with no stop or jump at the seam itself.', '',
             '| rows | synthesizer | rollout | pass | median pose mm | <=150 mm & speed 0.6-1.5 | '
             'failing: pose / speed / pelvis / seam / recog. | seam misses flowing through | '
             'median seam continuity |', '|---|---|---|---|---|---|---|---|---|']
    tables = [(f'model ({name})', name, rows) for name, rows in summary.items()]
    if replay is not None:
        tables.append(('real replay', 'served', document['replay_summary']))
    for what, name, rows in tables:
        for key, row in rows.items():
            if row:
                failing = row['failing']
                lines.append(f'| {what} | {name} | {key} | {row["pass"]}/{row["rows"]} | '
                             f'{row["pose_mm_median"]:.0f} | {row["issue_ok"]}/{row["rows"]} | '
                             + ' / '.join(str(failing[q]) for q in ('pose_mm', 'speed_ratio', 'pelvis_ratio',
                                                                    'seam_ratio', 'recognizer_ratio'))
                             + f' | {row["seam_fail_flowing"]}/{failing["seam_ratio"]} | '
                             f'{row["seam_continuity_median"]:.2f} |')
    lines += ['', "## The issue's first measurement redone (10 s, switch from the walk seed at once)", '',
              '| quantity | issue (predictor API) | here (served path) |', '|---|---|---|']
    for key, value in ISSUE_BASELINE.items():
        lines.append(f'| {key} | {value} | {reproduction[key]:.3g} |')
    lines.append(f'| seam_median | 0.13 (report: blend jump / real step) | '
                 f'{reproduction["seam_median"]:.3g} |')
    lines += ['', '## Real against real', '', '| label | compared | pose mm | speed | pelvis |',
              '|---|---|---|---|---|']
    for row in reference.rows:
        lines.append(f'| {row["label"]} | {row["source"]} | {row["pose_mm"]:.0f} | '
                     f'{row["speed_ratio"]:.2f} | '
                     f'{row["pelvis_ratio"]:.2f} |')
    for name, rows in results.items():
        lines += ['', f'## Per label, model, synthesizer `{name}` '
                  '(pose mm / speed / pelvis / seam / recog.)', '',
                  label_table(rows)]
    if replay is not None:
        lines += ['', '## Per label, real replay through the same Synthesizer', '',
                  label_table(replay['served'])]
    out.with_suffix('.md').write_text('\n'.join(lines) + '\n')
    print('\n'.join(lines))
    return 0


if __name__ == '__main__':
    sys.exit(main())
