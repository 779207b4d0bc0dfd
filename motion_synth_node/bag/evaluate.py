"""``motion-synth bag eval``: replay a bag offline, score it, write results.json, report.md and plots."""
from __future__ import annotations

import json
import math
import time
from collections import Counter
from pathlib import Path

import numpy as np

from motion_synth_node import render
from motion_synth_node.bag.replay import read_recording, replay, score_output, score_predictions
from motion_synth_node.evaluation import plots
from motion_synth_node.evaluation.metrics import HORIZONS_MS
from motion_synth_node.synthesizer import BLEND_S

RESULTS_FORMAT = 'motion_synth_bag_eval/1'
#: (metric key, row title) of the prediction table; a new SCORERS quantity adds a line here
PREDICTION_ROWS = (
    *((f'mpjpe_mm@{ms}ms', f'MPJPE {ms} ms (mm)') for ms in HORIZONS_MS),
    *((f'angle_error_deg@{ms}ms', f'angle error {ms} ms (°)') for ms in (80, 400, 1000)),
    ('bone_error_pct', 'bone-length error (%)'),
    ('energy_ratio', 'motion energy / real (1 = as lively)'),
    ('npss', 'NPSS of joint angles (lower = closer spectrum)'),
    ('nearest_real_pose_mm', 'distance to the nearest real pose of the recording, mean (mm)'),
    ('nearest_real_pose_mm_p95', 'distance to the nearest real pose, p95 (mm)'),
)


def evaluate_bag(bag, predictor, out, stride_s: float | None = None, seed_topic: str | None = None,
                 random_seed: int = 0, model_name: str = '', blend_s: float = BLEND_S,
                 frame_id: str | None = None) -> dict:
    """Replay ``bag`` through ``predictor``, score it and write ``out``/results.json, report.md, PNGs.

    ``frame_id``: the node's frame (skeleton messages in another are dropped); default: the frame
    most of each topic's messages carry.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    skeleton, fps = predictor.skeleton, predictor.fps
    started = time.perf_counter()
    recording = read_recording(bag, skeleton, seed_topic=seed_topic, frame_id=frame_id)
    read_s = time.perf_counter() - started
    results = {
        'format': RESULTS_FORMAT, 'bag': str(bag), 'storage': recording.storage,
        'model': {'name': model_name or getattr(predictor, 'name', type(predictor).__name__),
                  'fps': fps, 'joints': skeleton.num_joints, 'labels': list(predictor.label_names)},
        'topics': recording.topics, 'problems': list(recording.problems),
    }
    seed = recording.seed
    sent = Counter(label for _, label in recording.labels if label)
    for label, count in sorted(sent.items()):
        if label not in predictor.label_names:
            results['problems'].append(f'control_label {label!r} ({count} message{"s" if count > 1 else ""}) '
                                       f'is not a label of the model ({", ".join(predictor.label_names)}): '
                                       'the node ignores it and keeps its label')
    first = seed if seed is not None and seed.count else recording.output
    start = float(first.log_times[0]) if first is not None and first.count else 0.0
    results['labels_sent'] = [{'time_s': t - start, 'label': label} for t, label in recording.labels]
    if seed is not None and seed.count:
        span = float(seed.log_times[-1] - seed.log_times[0])
        stamps_sorted = np.sort(seed.stamps)
        steps = np.diff(stamps_sorted)
        results['seed'] = {
            'topic': seed.topic, 'type': seed.msgtype, 'frames': seed.count, 'duration_s': span,
            'dropped': dict(seed.dropped),
            'stamps_out_of_order': int((np.diff(seed.stamps) < 0).sum()),
            'stamps_repeated': int((steps == 0).sum()),
            'gaps_over_0.1s': int((steps > 0.1).sum()),
        }
        started = time.perf_counter()
        replayed = replay(recording, predictor, stride_s=stride_s, random_seed=random_seed, blend_s=blend_s)
        replay_s = time.perf_counter() - started
        results['replay'] = {'stride_s': replayed.stride_s,
                             'rejected_by_synthesizer': dict(replayed.rejected),
                             'seed_restarts': replayed.restarts, 'wall_s': replay_s, 'read_s': read_s,
                             'speed_vs_real_time': span / replay_s if replay_s > 0 else None,
                             'random_seed': random_seed, 'blend_s': blend_s}
        results['predictions'] = score_predictions(replayed, recording, skeleton, fps)
    output = score_output(recording, skeleton, fps, predictor=predictor)
    if output:
        results['recorded_output'] = output
    example = results.get('predictions', {}).pop('example', None)
    write_report(results, out, skeleton, fps, example)
    (out / 'results.json').write_text(json.dumps(_plain(results), indent=1) + '\n')
    return results


def _plain(value):
    """JSON-safe copy: NaN -> None, numpy -> Python."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _counts(counts: dict) -> str:
    return ', '.join(f'{value} {key}' for key, value in counts.items()) or 'none'


def _cell(value, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return '–'
    return f'{value:.{digits}g}' if abs(value) < 1000 else f'{value:.0f}'


def write_report(results: dict, out: Path, skeleton, fps: float, example: dict | None) -> Path:
    """Write report.md (and its PNGs) from ``results``; return its path."""
    lines = [f'# Bag replay evaluation: {Path(results["bag"]).name}', '',
             f'Model: **{results["model"]["name"]}** ({results["model"]["joints"]} joints, '
             f'{results["model"]["fps"]:g} fps). Bag: `{results["bag"]}` ({results["storage"]}).', '']
    if results['problems']:
        lines += ['## Problems found in the bag', '', *[f'- {line}' for line in results['problems']], '']
    lines += ['## Topics', '', '| topic | type | messages | use |', '|---|---|---|---|']
    lines += [f'| `{name}` | {info["type"]} | {info["messages"]} | {info["use"]} |'
              for name, info in results['topics'].items()]
    lines.append('')
    seed = results.get('seed')
    if seed:
        lines += ['## Seed stream (the ground truth)', '',
                  f'`{seed["topic"]}` ({seed["type"]}): {seed["frames"]} usable frames over '
                  f'{seed["duration_s"]:.1f} s; dropped: {_counts(seed["dropped"])}; stamps out of order: '
                  f'{seed["stamps_out_of_order"]}, repeated: {seed["stamps_repeated"]}; gaps over 0.1 s: '
                  f'{seed["gaps_over_0.1s"]}.', '']
        rep = results['replay']
        speed = rep['speed_vs_real_time']
        lines += [f'Replay: one horizon every {rep["stride_s"]:g} s of bag time (random seed '
                  f'{rep["random_seed"]}, blend {rep["blend_s"]:g} s), {rep["wall_s"]:.2f} s wall'
                  + (f' ({speed:.0f}x real time)' if speed else '') + f'; input the synthesizer refused: '
                  f'{_counts(rep["rejected_by_synthesizer"])}; seed track restarts (gaps, jumps): '
                  f'{rep["seed_restarts"]}.', '']
    predictions = results.get('predictions')
    if predictions:
        lines += ['## Predictions against what happened next', '',
                  f'{predictions["predictions"]} horizons (seeded from: {_counts(predictions["sources"])}); '
                  f'scored: {predictions["scored"]}; not scored: {_counts(predictions["not_scored"])}.', '']
        if 'model' in predictions:
            model, hold = predictions['model'], predictions['hold_last_seed']
            lines += ['| metric | model | hold last seed frame |', '|---|---|---|']
            lines += [f'| {title} | {_cell(model.get(key))} | {_cell(hold.get(key))} |'
                      for key, title in PREDICTION_ROWS if key in model]
            lines.append('')
            shown = {'model': 'replayed predictions', 'hold_last_seed': 'hold last seed frame'}
            curves = {shown[name]: np.asarray(curve) for name, curve in predictions['mpjpe_curve_mm'].items()}
            trajectory = (results.get('recorded_output') or {}).get('trajectory') or {}
            if trajectory.get('mpjpe_curve_mm'):
                curves['recorded synthesized/trajectory (mean)'] = np.asarray(trajectory['mpjpe_curve_mm'])
            plots.horizon_error_figure(out / 'horizon_error.png', curves, fps)
            lines += ['![MPJPE over the horizon](horizon_error.png)', '']
        if example is not None:
            render.pose_strip(out / 'example.png', {
                'ground truth': np.concatenate([example['seed'], example['truth']]),
                'seed + prediction': np.concatenate([example['seed'], example['generated']])},
                skeleton, fps, seconds=(len(example['seed']) + len(example['truth'])) / fps,
                title='one replayed window: 1 s seed, then the prediction',
                seed_frames=len(example['seed']))
            lines += ['![one window](example.png)', '']
    output = results.get('recorded_output')
    if output:
        lines += ["## The node's recorded output", '']
        stream = output.get('stream')
        if stream:
            lines += [f'`{stream["topic"]}`: {stream["frames"]} frames, {stream["rate_hz_stamps"]:.2f} Hz by '
                      f'stamp, {stream["frames_missing"]} frames missing from the 1/fps grid; scored against '
                      f'the seed at the same stamps: {stream["scored"]} frames.']
            if 'mpjpe_mm_mean' in stream:
                lines += ['', f'MPJPE mean {_cell(stream["mpjpe_mm_mean"])} mm, median '
                          f'{_cell(stream["mpjpe_mm_median"])} mm, p95 {_cell(stream["mpjpe_mm_p95"])} mm.']
                if 'lag_s' in stream:
                    lag_ms = stream['lag_s'] * 1e3
                    relation = (f'trails the input by about {lag_ms:.0f} ms' if lag_ms >= 0
                                else f'runs about {-lag_ms:.0f} ms ahead of the input')
                    lines += ['', f'It matches the real motion best {abs(lag_ms):.0f} ms '
                              f'{"earlier" if lag_ms >= 0 else "later"} (median MPJPE '
                              f'{_cell(stream["mpjpe_mm_median_at_lag"])} mm at that shift, '
                              f'{_cell(stream.get("mpjpe_mm_median_at_0"))} mm unshifted on the same frames, '
                              'those with truth at every shift searched): the output '
                              f'{relation} (lag_s {stream["lag_s"]:+.3f}; positive = behind).']
            else:
                lines += ['', stream['note']]
            if 'nearest_real_pose_mm' in stream:
                lines += ['', f'Pose realism of all {stream["frames"]} output frames (ground truth or not): '
                          f'distance to the nearest real pose of the recording, mean '
                          f'{_cell(stream["nearest_real_pose_mm"])} mm, p95 '
                          f'{_cell(stream["nearest_real_pose_mm_p95"])} mm.']
            realism = stream.get('label_realism')
            if realism is not None:
                lines += ['', 'Each output frame against the real poses of the label the node served when '
                          "it was logged (the model's motion database; nearest-pose distance, "
                          f'docs/evaluation.md); not scored: {_counts(realism["not_scored"])}.']
                if realism['by_label']:
                    lines += ['', '| label served | frames | nearest real pose, median mm | p95 mm |',
                              '|---|---|---|---|']
                    lines += [f'| {label} | {row["frames"]} | {_cell(row["nearest_pose_mm_median"])} | '
                              f'{_cell(row["nearest_pose_mm_p95"])} |'
                              for label, row in realism['by_label'].items()]
            lines.append('')
        trajectory = output.get('trajectory')
        if trajectory:
            lines += [f'`{trajectory["topic"]}`: {trajectory["messages"]} horizons, {trajectory["scored"]} '
                      'within the recorded seed; MPJPE at each time after the message stamp (its points '
                      'at their time_from_start, interpolated): ' + ', '.join(
                          f'{ms} ms {_cell(v)}' for ms, v in (trajectory.get('mpjpe_mm') or {}).items()), '']
    series = {}
    if predictions and predictions.get('per_prediction'):
        rows = predictions['per_prediction']
        series['replay: prediction at 1 s'] = ([r['time_s'] for r in rows],
                                               [r['mpjpe_mm@1000ms'] for r in rows])
    stream = (output or {}).get('stream') or {}
    if stream.get('timeline'):
        series['recorded output'] = (stream['timeline']['time_s'], stream['timeline']['mpjpe_mm'])
    if series:
        labels = [(entry['time_s'], entry['label']) for entry in results['labels_sent']]
        plots.error_timeline_figure(out / 'error_timeline.png', series, labels=labels)
        lines += ['![error over the recording](error_timeline.png)', '']
    path = out / 'report.md'
    path.write_text('\n'.join(lines) + '\n')
    return path
