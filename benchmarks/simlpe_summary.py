"""Markdown summary of benchmarks/simlpe_eval.sh: evaluate's numbers per model, the 3-seed LSTM of the
committed comparison beside them, and the interleaved batch-1 timing.

    .venv/bin/python benchmarks/simlpe_summary.py benchmarks/simlpe > benchmarks/simlpe/summary.md
"""
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
HORIZONS = (80, 160, 320, 400, 560, 1000)
COLUMNS = [*(f'mpjpe_mm@{ms}ms' for ms in HORIZONS), 'energy_ratio@10s', 'energy_ratio@30s',
           'control_accuracy', 'switch_accuracy', 'npss@30s', 'blend_discontinuity', 'ms_per_horizon']
TITLES = [*(f'MPJPE {ms} ms' for ms in HORIZONS), 'energy 10 s', 'energy 30 s', 'control acc.',
          'acc. after switch', 'NPSS 30 s', 'blend jump / real step', 'ms / 1 s horizon']


def cell(metric) -> str:
    if metric is None:
        return '–'
    text = f'{metric["mean"]:.3g}'
    return text + (f' ± {metric["std"]:.2g}' if metric.get('n', 1) > 1 else '')


def main():
    folder = Path(sys.argv[1])
    results = json.loads((folder / 'results.json').read_text())
    compare = json.loads((REPO / 'results/compare/results/results.json').read_text())
    timing = json.loads((folder / 'timing.json').read_text())
    groups = dict(results['groups'])
    print('# siMLPe against the LSTM and the shipped default (held-out pybullet takes)\n')
    print(f'Made by `bash benchmarks/simlpe_eval.sh`; evaluate command: `{results["command"]}`. '
          f'Held-out: {results["data"]["windows"]} test windows of {", ".join(results["data"]["takes"])}. '
          'One training seed per model here; `lstm (3 seeds, results/compare)` is the LSTM row of the '
          'committed comparison (same data, splits and evaluation settings, evaluated 2026-12-13), '
          '`lstm_timing_only` is a 3-step LSTM checkpoint whose accuracy means nothing (timing only).\n')
    print('| model | ' + ' | '.join(TITLES) + ' |')
    print('|---' * (len(TITLES) + 1) + '|')
    rows = list(groups.items())
    rows.insert(2, ('lstm (3 seeds, results/compare)', compare['groups']['lstm']))
    for name, group in rows:
        print(f'| {name} | ' + ' | '.join(cell(group['metrics'].get(key)) for key in COLUMNS) + ' |')
    print(f'\n## Batch-1 timing, interleaved (`{timing["command"]}`)\n')
    print(f'One torch thread, {timing["rounds"]} rounds; load average (1/5/15 min) '
          f'{timing["load_average_1_5_15_before"]} before, {timing["load_average_1_5_15_after"]} after '
          '(the 2 cores were shared with other jobs).\n')
    first = next(iter(timing['models']))
    print(f'| model | parameters | ms median | ms p10 | ms p90 | median / {first} |')
    print('|---|---|---|---|---|---|')
    for name, row in timing['models'].items():
        print(f'| {name} | {row["parameters"]:,} | {row["ms_median"]} | {row["ms_p10"]} | {row["ms_p90"]} | '
              f'{row[f"median_ratio_to_{first}"]} |')


if __name__ == '__main__':
    main()
