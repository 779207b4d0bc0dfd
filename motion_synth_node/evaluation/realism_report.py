"""The realism section of ``motion-synth report``: target tables, per-label pass/fail, switch heatmaps.

Reads what ``evaluation/realism.py`` wrote into ``results.json`` (per group
``realism`` rows averaged over training seeds, and ``realism_reference``).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from motion_synth_node.evaluation.realism import OWN, SWITCH, within_first_bound

_SHORT = {'pose_mm': 'pose mm', 'speed_ratio': 'speed', 'pelvis_ratio': 'pelvis', 'seam_ratio': 'seam',
          'recognizer_ratio': 'recog.', 'foot_depth_max_mm': 'foot below floor max mm'}
_CELL_KEYS = ('pose_mm', 'speed_ratio', 'pelvis_ratio', 'seam_ratio', 'recognizer_ratio')


def _number(value, key: str = '') -> str:
    """Millimetres (``key`` ending in mm) as whole numbers, ratios with two decimals, '–' when missing."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return '–'
    return f'{value:.0f}' if key.endswith('mm') else f'{value:.2f}'


def _median(rows, key):
    values = np.array([r[key] for r in rows if r.get(key) is not None], dtype=np.float64)
    values = values[np.isfinite(values)]
    return float(np.median(values)) if values.size else None


def _lengths(rows, condition) -> list:
    return sorted({r['seconds'] for r in rows if r['condition'] == condition})


def _targets_text(targets: dict) -> str:
    parts = []
    for key, (low, high) in targets.items():
        name = _SHORT.get(key, key)
        parts.append(f'{name} ≤ {high:g}' if low is None else f'{name} ≥ {low:g}' if high is None
                     else f'{name} {low:g}-{high:g}')
    return ', '.join(parts)


def summary_table(groups: dict, display) -> str:
    """Return a row per group, variant, condition and length: medians over labels and rows passing."""
    lines = ['| model | synthesizer | rollout | pose mm | speed | pelvis | seam | recog. | foot max mm '
             '| all targets | ≤150 mm & speed 0.6-1.5 |', '|' + '---|' * 11]
    for group, summary in groups.items():
        for variant, rows in (summary.get('realism') or {}).items():
            for condition in (OWN, SWITCH):
                for seconds in _lengths(rows, condition):
                    chosen = [r for r in rows if r['condition'] == condition and r['seconds'] == seconds]
                    ok = sum(1 for r in chosen if within_first_bound(r))
                    worst_foot = max((r['foot_depth_max_mm'] or 0) for r in chosen)
                    where = 'own seed' if condition == OWN else 'after switch'
                    lines.append(
                        f'| {display(group)} | {variant} | {where}, {seconds:g} s | '
                        + ' | '.join(_number(_median(chosen, k), k) for k in _CELL_KEYS)
                        + f' | {_number(worst_foot, "mm")} | {sum(r["pass"] for r in chosen)}/{len(chosen)} '
                        f'| {ok}/{len(chosen)} |')
    return '\n'.join(lines)


def _cell(rows) -> str:
    """One table cell: pose / speed / pelvis / seam / recog. of one row, or medians of several + passes."""
    if not rows:
        return '–'
    values = ' / '.join(_number(_median(rows, k), k) for k in _CELL_KEYS)
    passed = sum(1 for r in rows if r['pass'])
    verdict = '✓' if passed == len(rows) else '✗'
    return f'{values} {verdict}' if len(rows) == 1 else f'{values} {passed}/{len(rows)} {verdict}'


def label_table(rows: list) -> str:
    """Return per label, condition and length: pose mm / speed / pelvis / seam / recog. and the verdict."""
    columns = [(c, s) for c in (OWN, SWITCH) for s in _lengths(rows, c)]
    header = ' | '.join(f'{"own seed" if c == OWN else "after switch (median over sources)"} {s:g} s'
                        for c, s in columns)
    lines = [f'| label | {header} |', '|' + '---|' * (len(columns) + 1)]
    for label in sorted({r['label'] for r in rows}):
        cells = [_cell([r for r in rows if r['label'] == label and r['condition'] == c and r['seconds'] == s])
                 for c, s in columns]
        lines.append(f'| {label} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def reference_table(reference: dict) -> str:
    """Return the real-against-real rows."""
    lines = ['| label | real motion compared | pose mm | speed | pelvis | foot max mm |', '|' + '---|' * 6]
    for row in reference.get('rows', []):
        lines.append(f'| {row["label"]} | {row["source"]} | {_number(row["pose_mm"], "mm")} | '
                     f'{_number(row["speed_ratio"])} | {_number(row["pelvis_ratio"])} | '
                     f'{_number(row["foot_depth_max_mm"], "mm")} |')
    return '\n'.join(lines)


def switch_heatmap(path: Path, rows: list, title: str) -> bool:
    """Plot nearest-pose distance (mm) source label x conditioned label at the first switch length.

    The diagonal is the label from its own seed. Returns False (no file) without switch rows.
    """
    switch = [r for r in rows if r['condition'] == SWITCH]
    if not switch:
        return False
    seconds = min(r['seconds'] for r in switch)
    labels = sorted({r['label'] for r in rows})
    sources = sorted({r['source'] for r in switch})
    matrix = np.full((len(sources), len(labels)), np.nan)
    for r in rows:
        if r['seconds'] == seconds and r['source'] in sources and r['pose_mm'] is not None:
            matrix[sources.index(r['source']), labels.index(r['label'])] = r['pose_mm']
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    figure, axes = plt.subplots(figsize=(1.5 + 0.5 * len(labels), 2.4 + 0.45 * len(sources)))
    image = axes.imshow(matrix, cmap='viridis_r', vmin=0, vmax=max(60.0, float(np.nanmax(matrix))))
    for i in range(len(sources)):
        for j in range(len(labels)):
            if np.isfinite(matrix[i, j]):
                axes.text(j, i, f'{matrix[i, j]:.0f}', ha='center', va='center', fontsize=6,
                          color='white' if matrix[i, j] > 60 else 'black')
    axes.set_xticks(range(len(labels)), labels, rotation=60, ha='right', fontsize=7)
    axes.set_yticks(range(len(sources)), sources, fontsize=7)
    axes.set_xlabel('conditioned label')
    axes.set_ylabel('switched from')
    axes.set_title(f'{title}: nearest-pose distance (mm), {seconds:g} s after the switch', fontsize=8)
    figure.colorbar(image, ax=axes, fraction=0.03)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return True


def realism_section(document: dict, out_dir: Path, display) -> list[str]:
    """Return the report's Markdown lines on realism (empty when the results have none); writes heatmaps."""
    reference = document.get('realism_reference')
    groups = document['groups']
    if not reference or not any(g.get('realism') for g in groups.values()):
        return []
    lines = [
        '## Realism of the served motion (Synthesizer, long rollouts)', '',
        'Every label rolled out through `Synthesizer.next_horizon` (the path the node serves, with the '
        'synthesizer options listed per row) from its own stored seed window and after a `set_label` switch '
        'from other labels; each quantity on the last half of the rollout against the real training frames '
        'of the conditioned label (definitions in `docs/evaluation.md`). Targets (issue 9): '
        f'{_targets_text(reference["targets"])}.', '',
        'Real against real (what a real take scores):', '', reference_table(reference), '',
        'Medians over the conditioned labels; "all targets": rows meeting every target; the last column is '
        'the looser bound the issue first measured. For a model of several training seeds the quantities '
        'are seed means and a row counts only where it meets the bound in every seed:', '',
        summary_table(groups, display), '',
    ]
    for group, summary in groups.items():
        for variant, rows in (summary.get('realism') or {}).items():
            lines += [f'### {display(group)}, synthesizer `{variant}`: per label '
                      '(pose mm / speed / pelvis / seam / recog.; ✓ = every target met, in every row of '
                      'the cell and every training seed)', '',
                      label_table(rows), '']
            name = f'realism_switch_{group}_{variant}.png'
            if switch_heatmap(out_dir / name, rows, f'{display(group)} ({variant})'):
                lines += [f'![switch matrix {group} {variant}]({name})', '']
    return lines
