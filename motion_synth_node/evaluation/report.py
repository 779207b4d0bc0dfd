"""``motion-synth report``: Markdown, plots and animations from ``motion-synth evaluate`` results.

Everything in the report is computed from ``results.json`` and
``samples.safetensors``; the section on the paper's claims compares the
measured numbers and says for each claim whether they agree. Without
``samples.safetensors`` (it is not committed) the figures drawn from the
generations are kept from ``out_dir`` where an earlier report left them.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from motion_synth_node import render
from motion_synth_node.errors import MotionSynthError
from motion_synth_node.evaluation import plots
from motion_synth_node.evaluation.evaluate import RESULTS_FORMAT
from motion_synth_node.evaluation.realism_report import realism_section
from motion_synth_node.json_file import read_json
from motion_synth_node.skeleton import Skeleton

# Group names the claims refer to, with the names the report shows.
PAPER_MODEL = 'attention_wgan_gp'
NO_ATTENTION = 'wgan_gp'
NO_SKEL_BLEND = 'attention_wgan_gp_no_skel_blend'
LSTM = 'lstm'
ZERO_VELOCITY = 'zero_velocity'
DISPLAY_NAMES = {
    PAPER_MODEL: 'Attention WGAN-GP',
    NO_ATTENTION: 'WGAN-GP (no attention)',
    NO_SKEL_BLEND: 'Attention WGAN-GP w/o L_skel, L_blend',
    LSTM: 'LSTM baseline',
    'simlpe': 'siMLPe',
    'simlpe_wgan_gp': 'WGAN-GP, siMLPe generator',
    ZERO_VELOCITY: 'zero-velocity baseline',
    'default': 'shipped default model',
}
#: an energy ratio below this after 30 s counts as a collapse to a (mean) still pose
COLLAPSE_RATIO = 0.25

#: pose strips are drawn of generations this long (where the samples are)
STRIP_SECONDS = (10, 30)

# (metric key, column title, better: 'lower' | 'higher' | 'one' (closest to 1))
SHORT_TABLE = [
    ('angle_deviation_deg', 'Fig. 2 mean-angle dev. (°)', 'lower'),
    ('angle_deviation_paired_deg', 'per-motion mean-angle dev. (°)', 'lower'),
    ('angle_error_deg@80ms', 'angle err. 80 ms (°)', 'lower'),
    ('angle_error_deg@400ms', 'angle err. 400 ms (°)', 'lower'),
    ('angle_error_deg@1000ms', 'angle err. 1000 ms (°)', 'lower'),
    ('mpjpe_mm@80ms', 'MPJPE 80 ms', 'lower'),
    ('mpjpe_mm@160ms', 'MPJPE 160 ms', 'lower'),
    ('mpjpe_mm@320ms', 'MPJPE 320 ms', 'lower'),
    ('mpjpe_mm@400ms', 'MPJPE 400 ms', 'lower'),
    ('mpjpe_mm@560ms', 'MPJPE 560 ms', 'lower'),
    ('mpjpe_mm@1000ms', 'MPJPE 1000 ms', 'lower'),
    ('blend_discontinuity', 'blend jump / real step', 'one'),
]
LONG_TABLE = [
    ('bone_error_raw_pct@1s', 'network bone err. 1 s (%)', 'lower'),
    ('bone_error_raw_pct@10s', 'network bone err. 10 s (%)', 'lower'),
    ('bone_error_raw_pct@30s', 'network bone err. 30 s (%)', 'lower'),
    ('bone_error_pct@30s', 'served bone err. 30 s (%)', 'lower'),
    ('energy_ratio@1s', 'energy ratio 1 s', 'one'),
    ('energy_ratio@10s', 'energy ratio 10 s', 'one'),
    ('energy_ratio@30s', 'energy ratio 30 s', 'one'),
    ('npss@1s', 'NPSS 1 s', 'lower'),
    ('npss@10s', 'NPSS 10 s', 'lower'),
    ('npss@30s', 'NPSS 30 s', 'lower'),
]
CONTROL_TABLE = [
    ('control_accuracy', 'control accuracy', 'higher'),
    ('switch_success', 'switch shown', 'higher'),
    ('switch_latency_frames', 'switch latency (frames, of the switches shown)', 'lower'),
    ('switch_accuracy', 'accuracy after switch', 'higher'),
    ('diversity_mm', 'diversity (mm)', 'higher'),
    ('ms_per_horizon', 'ms per 1 s horizon', 'lower'),
]


def display(group: str) -> str:
    """Return the name the report shows for a group."""
    return DISPLAY_NAMES.get(group, group)


def load_results(results_dir) -> tuple[dict, dict]:
    """Return (results.json document, samples: run index -> dict of arrays + names).

    The samples are ``{}`` when ``samples.safetensors`` is absent; a file
    that is there but unreadable is an error.
    """
    from safetensors import SafetensorError, safe_open
    results_dir = Path(results_dir)
    path = results_dir / 'results.json'
    document = read_json(path, 'evaluation results', MotionSynthError,
                         hint='; run `motion-synth evaluate` first')
    if document.get('format') != RESULTS_FORMAT:
        raise MotionSynthError(f'{path}: not evaluation results (format {document.get("format")!r})')
    samples = {}
    samples_path = results_dir / 'samples.safetensors'
    if not samples_path.exists():
        return document, samples
    try:
        with safe_open(str(samples_path), framework='numpy') as handle:
            names = json.loads((handle.metadata() or {}).get('runs', '{}'))
            for index, info in names.items():
                samples[int(index)] = {**info, **{key: handle.get_tensor(f'{index}/{key}')
                                                  for key in ('seed', 'generated', 'truth')}}
    except (OSError, SafetensorError, KeyError, json.JSONDecodeError) as error:
        raise MotionSynthError(f'{samples_path}: cannot read samples ({error})') from None
    return document, samples


def _stat(group: dict, key: str) -> tuple[float | None, float | None]:
    entry = group['metrics'].get(key) or {}
    return entry.get('mean'), entry.get('std')


def format_stat(mean, std, digits: int = 3) -> str:
    """Return 'mean ± std' (or 'mean' for one run, '–' when missing)."""
    if mean is None or (isinstance(mean, float) and not math.isfinite(mean)):
        return '–'
    text = f'{mean:.{digits}g}' if abs(mean) < 1000 else f'{mean:.0f}'
    if std is not None:
        text += f' ± {std:.2g}'
    return text


def _score(value: float, better: str) -> float:
    """Smaller is better."""
    if better == 'lower':
        return value
    if better == 'higher':
        return -value
    return abs(math.log(max(value, 1e-6)))  # closest to 1


def markdown_table(groups: dict, columns) -> str:
    """Return a Markdown table of groups x metric columns, the best value of each column in bold."""
    names = list(groups)
    header = '| model | runs | ' + ' | '.join(title for _, title, _ in columns) + ' |'
    lines = [header, '|' + '---|' * (len(columns) + 2)]
    best = {}
    for key, _, better in columns:
        values = [(_score(m, better), name) for name in names
                  if (m := _stat(groups[name], key)[0]) is not None]
        if values:
            best[key] = min(values)[1]
    for name in names:
        cells = []
        for key, _, _ in columns:
            text = format_stat(*_stat(groups[name], key))
            cells.append(f'**{text}**' if best.get(key) == name and len(names) > 1 else text)
        lines.append(f'| {display(name)} | {len(groups[name]["runs"])} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


class Verdict:
    """One claim of the paper, checked against the results."""

    def __init__(self, claim: str, verdict: str, evidence: list[str]):
        self.claim, self.verdict, self.evidence = claim, verdict, evidence

    def markdown(self) -> str:
        """Return the claim as a Markdown list item."""
        evidence = ''.join(f'\n  - {line}' for line in self.evidence)
        head, _, detail = self.verdict.partition(';')
        detail = f' ({detail.strip()})' if detail else ''
        return f'- **{head.upper()}**{detail} — {self.claim}{evidence}'


def _beyond_spread(mean_a: float, std_a: float, mean_b: float, std_b: float, better: str) -> bool:
    """Whether two seed means differ by more than the sum of their spreads, on the scale they are judged.

    'closest to 1' compares |log r|, so its spread is the relative one (std / mean, the spread of log r).
    """
    if better != 'one':
        return abs(mean_a - mean_b) > std_a + std_b
    spread = std_a / max(abs(mean_a), 1e-6) + std_b / max(abs(mean_b), 1e-6)
    return abs(_score(mean_a, better) - _score(mean_b, better)) > spread


def _best_of(groups: dict, model: str, others: list, key: str, better: str) -> tuple[bool | None, bool, str]:
    """Whether ``model`` is the best of ``others`` on one metric: (best?, resolved?, evidence).

    Resolved for: better than every other beyond the seed spread; against: some other is better than it
    beyond the spread. Otherwise unresolved, whatever the order of the means.
    """
    ranked = sorted((_score(m, better), name) for name in [model, *others]
                    if (m := _stat(groups[name], key)[0]) is not None)
    if len(ranked) < 2 or model not in [name for _, name in ranked]:
        return None, False, f'{key}: not measured'
    pairs = [_versus(groups, model, other, key, better) for _, other in ranked if other != model]
    best = all(win for win, _, _ in pairs)
    if best:
        resolved = all(clear for _, clear, _ in pairs)
    else:
        resolved = any(clear and not win for win, clear, _ in pairs)
    if best and resolved:
        note = 'best, beyond the seed spread of every other'
    elif resolved:
        note = 'another is better beyond the seed spread'
    else:
        note = ('best' if best else 'not best') + ', within the seed spread'
    return best, resolved, (f'{key} (best first): ' + ', '.join(
        f'{display(n)} {format_stat(*_stat(groups[n], key))}' for _, n in ranked) + f' ({note})')


def _ranking(groups: dict, model: str, others: list, checks) -> tuple[str, list[str]]:
    """Judge "``model`` is the best of ``others``" on ``checks``; only rankings beyond the spread count."""
    return _tally([_best_of(groups, model, others, key, better) for key, better in checks], 'rankings')


def _tally(results: list, what: str) -> tuple[str, list[str]]:
    """Turn (for the claim?, beyond the seed spread?, evidence) per metric into (verdict, evidence).

    No resolved one: 'inconclusive' (how many lean towards the claim is said); otherwise
    'agrees' / 'disagrees' / 'mixed' by the resolved ones. ``what``: 'differences' or 'rankings'.
    """
    measured = [(win, clear) for win, clear, _ in results if win is not None]
    evidence = [line for _, _, line in results]
    if not measured:
        return 'not tested', evidence
    resolved = [win for win, clear in measured if clear]
    if not resolved:
        leaning = sum(win for win, _ in measured)
        return (f'inconclusive; 0 of {len(measured)} {what} beyond the seed spread, '
                f'{leaning} of {len(measured)} lean towards the claim'), evidence
    share = sum(resolved) / len(resolved)
    verdict = 'agrees' if share == 1 else 'disagrees' if share == 0 else 'mixed'
    return (f'{verdict}; {len(resolved)} of {len(measured)} {what} beyond the seed spread, '
            f'{sum(resolved)} of them for the claim'), evidence


def _versus(groups: dict, model: str, other: str, key: str,
            better: str) -> tuple[bool | None, bool, str]:
    """Compare ``model`` with ``other`` on one metric: (model better?, beyond the seed spread?, evidence)."""
    mean_a, std_a = _stat(groups[model], key)
    mean_b, std_b = _stat(groups[other], key)
    if mean_a is None or mean_b is None:
        return None, False, f'{key}: not measured'
    wins = _score(mean_a, better) < _score(mean_b, better)
    clear = std_a is not None and std_b is not None and _beyond_spread(mean_a, std_a, mean_b, std_b, better)
    if std_a is None and std_b is None:
        note = 'single runs, no seed spread'
    else:
        note = 'difference larger than the seed spread' if clear else 'within the seed spread'
    return wins, clear, (f'{key}: {display(model)} {format_stat(mean_a, std_a)} vs {display(other)} '
                         f'{format_stat(mean_b, std_b)} ({"better" if wins else "worse"}; {note})')


def _majority(groups, model, other, checks) -> tuple[str, list[str]]:
    """Judge ``model`` against ``other`` on ``checks``, counting only differences beyond the seed spread."""
    return _tally([_versus(groups, model, other, key, better) for key, better in checks], 'differences')


def _frozen_pose_note(groups: dict, learned: list) -> str:
    """Return what the zero-velocity baseline scores on both Fig. 2 deviations against the learned models."""
    parts = []
    for key, name in (('angle_deviation_deg', 'Fig. 2'), ('angle_deviation_paired_deg', 'per-motion')):
        zero = _stat(groups[ZERO_VELOCITY], key)[0]
        learned_means = [m for n in learned if (m := _stat(groups[n], key)[0]) is not None]
        if zero is None or not learned_means:
            continue
        where = 'at or below' if zero <= min(learned_means) else 'above'
        parts.append(f'{format_stat(zero, None)}° on the {name} deviation ({where} the best learned model, '
                     f'{format_stat(min(learned_means), None)}°)')
    return ('the zero-velocity baseline, a frozen pose, scores ' + ' and '.join(parts) + ': where it is '
            'at or below the learned models, that deviation cannot tell a frozen pose from motion (a mean '
            "angle over windows that start at every phase of a cycle stays near the truth's for a frozen "
            'pose too)')


def check_claims(groups: dict) -> list[Verdict]:
    """Check the paper's claims (Section III-C, Figs. 1-2) against aggregated results."""
    verdicts = []
    # claims compare the model kinds trained alike; other groups (e.g. the shipped default, trained
    # with another budget) are shown in the tables but not ranked here
    learned = [name for name in groups if name in (PAPER_MODEL, NO_ATTENTION, NO_SKEL_BLEND, LSTM)]

    def missing(*names):
        absent = [display(n) for n in names if n not in groups]
        return f'no {" / ".join(absent)} in these results' if absent else None

    # Fig. 2: the Attention WGAN-GP deviates least from the ground-truth mean angle
    claim = ("Fig. 2: the Attention WGAN-GP's mean joint angle stays closest to the ground truth "
             'over 70 frames.')
    if (why := missing(PAPER_MODEL)) or len(learned) < 2:
        verdicts.append(Verdict(claim, 'not tested', [why or 'fewer than two learned models']))
    else:
        others = [name for name in learned if name != PAPER_MODEL]
        verdict, evidence = _ranking(groups, PAPER_MODEL, others, [
            ('angle_deviation_deg', 'lower'), ('angle_deviation_paired_deg', 'lower')])
        if ZERO_VELOCITY in groups:
            evidence.append(_frozen_pose_note(groups, learned))
        verdicts.append(Verdict(claim, verdict, evidence))

    # LSTM: starts close to the ground truth, then collapses to a mean pose
    claim = 'The LSTM starts close to the ground truth but collapses into a mean pose (mean angles decrease).'
    if why := missing(LSTM):
        verdicts.append(Verdict(claim, 'not tested', [why]))
    else:
        ratio, ratio_std = _stat(groups[LSTM], 'energy_ratio@30s')
        curve = np.asarray(groups[LSTM]['curves'].get('mean_angle_generated') or [], dtype=float)
        truth = np.asarray(groups[LSTM]['curves'].get('mean_angle_truth') or [], dtype=float)
        evidence = [f'energy ratio after 30 s: {format_stat(ratio, ratio_std)} '
                    f'(collapse if < {COLLAPSE_RATIO})']
        if len(curve) > 1 and len(truth) == len(curve):
            slope = float(np.polyfit(np.arange(len(curve)), curve - truth, 1)[0]) * len(curve)
            evidence.append(f'mean angle minus ground truth changes by {slope:+.2f}° '
                            f'over {len(curve)} frames')
        early = _stat(groups[LSTM], 'angle_error_deg@80ms')
        if early[0] is not None:
            evidence.append(f'angle error at 80 ms: {format_stat(*early)}°')
        verdict = 'not tested' if ratio is None else 'agrees' if ratio < COLLAPSE_RATIO else 'disagrees'
        verdicts.append(Verdict(claim, verdict, evidence))

    # attention helps
    claim = 'Adding attention to the WGAN-GP improves the generated motion.'
    if why := missing(PAPER_MODEL, NO_ATTENTION):
        verdicts.append(Verdict(claim, 'not tested', [why]))
    else:
        verdicts.append(Verdict(claim, *_majority(groups, PAPER_MODEL, NO_ATTENTION, [
            ('angle_deviation_paired_deg', 'lower'), ('mpjpe_mm@1000ms', 'lower'),
            ('npss@10s', 'lower'), ('npss@30s', 'lower'), ('energy_ratio@30s', 'one')])))

    # skeleton and blend losses help
    claim = 'Without the skeleton and blend losses the motion degrades (bones, continuity, accuracy).'
    if why := missing(PAPER_MODEL, NO_SKEL_BLEND):
        verdicts.append(Verdict(claim, 'not tested', [why]))
    else:
        verdicts.append(Verdict(claim, *_majority(groups, PAPER_MODEL, NO_SKEL_BLEND, [
            ('bone_error_raw_pct@1s', 'lower'),          # one generated window: what L_skel trains
            ('blend_discontinuity', 'one'),
            ('angle_deviation_paired_deg', 'lower'), ('mpjpe_mm@1000ms', 'lower')])))

    # only the Attention WGAN-GP stays realistic over 10 s and 30 s
    claim = 'Only the Attention WGAN-GP generates realistic motion over 10 s and 30 s (Fig. 1).'
    if (why := missing(PAPER_MODEL)) or len(learned) < 2:
        verdicts.append(Verdict(claim, 'not tested', [why or 'fewer than two learned models']))
    else:
        others = [name for name in learned if name != PAPER_MODEL]
        verdicts.append(Verdict(claim, *_ranking(groups, PAPER_MODEL, others, [
            ('energy_ratio@10s', 'one'), ('energy_ratio@30s', 'one'), ('npss@30s', 'lower'),
            ('bone_error_raw_pct@30s', 'lower')])))

    # beats the LSTM
    claim = 'The Attention WGAN-GP outperforms the LSTM baseline, especially over long horizons.'
    if why := missing(PAPER_MODEL, LSTM):
        verdicts.append(Verdict(claim, 'not tested', [why]))
    else:
        verdicts.append(Verdict(claim, *_majority(groups, PAPER_MODEL, LSTM, [
            ('angle_deviation_paired_deg', 'lower'), ('mpjpe_mm@1000ms', 'lower'),
            ('energy_ratio@30s', 'one'), ('npss@30s', 'lower'), ('bone_error_raw_pct@30s', 'lower')])))
    return verdicts


def claims_section(groups: dict) -> list[str]:
    """Return the report's Markdown lines on the paper's claims, verdicts computed from ``groups``."""
    lines = [
        "## How our numbers compare with the paper's claims",
        '',
        'Each verdict below is computed from the table above (see `motion_synth_node/evaluation/report.py`).',
        'Where model kinds are compared or ranked metric by metric, only differences larger than the seed '
        'spread count (for ratios judged by their closeness to 1, on the log scale); with none, the '
        'verdict is inconclusive.',
        '',
    ]
    claim_groups = (PAPER_MODEL, NO_ATTENTION, NO_SKEL_BLEND, LSTM)      # what the claims rank
    others = [display(g) for g in groups if g not in claim_groups]
    if others:
        lines += [f'Ranked among the model kinds trained alike; not ranked: {", ".join(others)}.', '']
    verdicts = check_claims(groups)
    counts = {}
    for verdict in verdicts:
        key = verdict.verdict.split(';')[0].replace(' (mostly)', '')
        counts[key] = counts.get(key, 0) + 1
    said = ' and '.join(f'{kind[:-1]} with {counts[kind]}' for kind in ('agrees', 'disagrees')
                        if kind in counts)
    rest = ', '.join(f'{n} {"is" if n == 1 else "are"} {kind}' for kind, n in counts.items()
                     if kind not in ('agrees', 'disagrees'))
    summary = f'our numbers {said}' + (f'; {rest}' if rest else '') if said else rest
    lines += [f'In short: of {len(verdicts)} claims, {summary}.', '']
    return lines + [verdict.markdown() for verdict in verdicts]


def control_table(document: dict) -> str:
    """Return per-label control accuracy (recogniser on generated motion) beside its real-data accuracy."""
    groups = document['groups']
    runs_by_group = {}
    for run in document['runs']:
        runs_by_group.setdefault(run['group'], []).append(run)
    real = document['recognizer']['real_per_label']
    labels = list(real)
    lines = ['| label | reference split | recogniser on real | '
             + ' | '.join(display(g) for g in groups) + ' |', '|' + '---|' * (len(groups) + 3)]
    split_of = document['data'].get('reference_split', {})
    for label in labels:
        cells = []
        for group in groups:
            values = [run['per_label']['control_accuracy'].get(label) for run in runs_by_group[group]]
            values = [v for v in values if v is not None]
            cells.append(f'{np.mean(values):.2f}' if values else '–')
        lines.append(f'| {label} | {split_of.get(label, "?")} | {real[label]:.2f} | '
                     + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def _caveats(document: dict) -> list[str]:
    """Return Markdown lines warning about what limits these particular results."""
    lines = []
    accuracy = document['recognizer']['real_accuracy']
    if accuracy < 0.7:
        lines.append(f'- Caution: the recogniser reads only {accuracy:.2f} of real held-out motion '
                     'correctly, so control accuracies below that say little.')
    single = [display(g) for g, v in document['groups'].items() if len(v['runs']) == 1 and g != ZERO_VELOCITY]
    if single:
        lines.append(f'- Single runs (no spread over training seeds): {", ".join(single)}.')
    from_train = [k for k, v in document['data'].get('reference_split', {}).items() if v == 'train']
    if from_train:
        lines.append(f'- {len(from_train)} of {len(document["label_names"])} labels have no held-out take; '
                     'their long-horizon and control numbers are measured against training motion.')
    return lines


def _count(number: int, noun: str) -> str:
    return f'{number} {noun}' + ('' if number == 1 else 's')


def report_command(results_dir, out_dir, title: str, notes=()) -> str:
    """Return the ``motion-synth report`` command line that writes this report again (shell-quoted)."""
    import shlex

    words = ['motion-synth', 'report', str(results_dir), '--out', str(out_dir), '--title', title]
    words += [part for note in notes for part in ('--note', note)]
    return shlex.join(words)


def _sample_figures(samples: dict, out_dir: Path, skeleton, fps: float) -> tuple[list, list]:
    """Draw the pose strips and the 10 s animations of each group's first sample.

    Returns (strips: (seconds, file name), animations: (group, file name)).
    """
    sample_of = {}
    for index in sorted(samples):
        sample_of.setdefault(samples[index]['group'], samples[index])
    truth = next(iter(sample_of.values()))
    rows = {'ground truth': truth['truth']}
    rows.update({display(g): s['generated'] for g, s in sample_of.items()})
    strips = []
    for seconds in STRIP_SECONDS:
        if max(len(s['generated']) for s in sample_of.values()) >= seconds * fps:
            name = f'poses_{seconds}s.png'
            caption = (f'{seconds} s generations ({truth["label"]}) beside the ground truth '
                       f'({len(truth["truth"]) / fps:.0f} s real clip)')
            render.pose_strip(out_dir / name, rows, skeleton, fps, seconds, title=caption)
            strips.append((seconds, name))
    animations = []
    for group, sample in sample_of.items():
        name = f'generation_{group}.gif'
        generated = sample['generated'][:int(round(10 * fps))]
        titles = [f'{display(group)} {frame / fps:4.1f}s' for frame in range(0, len(generated), 3)]
        render.animate(out_dir / name, generated, skeleton, titles, every=3, gif_fps=fps / 3,
                       ghost=sample['truth'])
        animations.append((group, name))
    return strips, animations


def _kept_sample_figures(out_dir: Path, groups: dict) -> tuple[list, list]:
    """Return the pose strips and animations an earlier report left in ``out_dir`` (same names)."""
    strips = [(seconds, f'poses_{seconds}s.png') for seconds in STRIP_SECONDS
              if (out_dir / f'poses_{seconds}s.png').is_file()]
    animations = [(group, f'generation_{group}.gif') for group in groups
                  if (out_dir / f'generation_{group}.gif').is_file()]
    return strips, animations


def write_report(results_dir, out_dir, title: str = 'Motion synthesis evaluation', notes=()) -> Path:
    """Write ``report.md`` with tables, plots and animations into ``out_dir``; return its path."""
    document, samples = load_results(results_dir)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    groups = document['groups']
    skeleton = Skeleton.from_dict(document['skeleton'])
    fps = float(document['fps'])
    config = document['config']

    # --- figures ---
    first = next(iter(groups.values()))['curves']
    def curve(key):
        return {display(g): v['curves'][key] for g, v in groups.items()}

    plots.mean_angle_figure(out_dir / 'mean_angle.png', first['mean_angle_truth'],
                            curve('mean_angle_generated'), curve('angle_deviation'),
                            curve('angle_deviation_paired'), fps)
    plots.energy_figure(out_dir / 'energy.png', curve('energy_ratio_per_second'))
    if samples:
        strips, animations = _sample_figures(samples, out_dir, skeleton, fps)
        kept = []
    else:
        strips, animations = _kept_sample_figures(out_dir, groups)
        missing = f'> `{Path(results_dir).name}/samples.safetensors` is absent: '
        if strips or animations:
            kept = [missing + 'the pose strips and animations below are kept from an earlier report in '
                    f'this folder ({_count(len(strips), "strip")}, {len(animations)} of {len(groups)} '
                    'animations); every table and the other figures are made from `results.json` now.', '']
        else:
            kept = [missing + 'no pose strips or animations (none were left in this folder either); every '
                    'table and the other figures are made from `results.json`.', '']

    # --- text ---
    data = document['data']
    lines = [f'# {title}', '']
    lines += [f'> {note}' for note in notes] + ([''] if notes else []) + kept
    lines += [
        f'Generated by `motion-synth report` from `{Path(results_dir).name}/results.json` '
        f'(evaluated {document["created"]}). Metric definitions: `docs/evaluation.md`.',
        '',
        f'Regenerate the results with `{document.get("command", "motion-synth evaluate ...")}`'
        f' and this report alone with `{report_command(results_dir, out_dir, title, notes)}`.',
        '',
        '## Data',
        '',
        f'- Held-out windows: {data["windows"]} from the `{data["split"]}` split (takes: '
        f'{", ".join(data.get("takes") or []) or "?"}), {data["window_frames"]} frames each '
        f'({data["seed_frames"]} seed frames + ground-truth future) at {fps:g} fps; labels '
        f'{", ".join(f"{k} ({v})" for k, v in data["windows_per_label"].items())}.',
        f'- Long rollouts ({", ".join(str(s) for s in config["long_seconds"])} s) start from '
        f'{config["long_seeds_per_label"]} real seed(s) per label; their real reference motion comes from '
        'the first split in ' + ', '.join(config['reference_splits']) + ' that has the label ('
        + ', '.join(f'{k}: {v}' for k, v in data.get('reference_split', {}).items()) + '). Labels '
        'without a held-out take are compared with training motion.',
        f"- Recogniser (trained on real training windows only, not the GAN's classifier C): accuracy "
        f'{document["recognizer"]["real_accuracy"]:.2f} on the held-out windows — the ceiling for control '
        'accuracy on those labels.',
        *_caveats(document),
        '',
        '## Results (mean ± sample std over training seeds; best per column in bold)',
        '',
        '### Short horizon (held-out ground truth; MPJPE in mm)',
        '',
        markdown_table(groups, SHORT_TABLE),
        '',
        '### Long horizon (autoregressive rollouts)',
        '',
        markdown_table(groups, LONG_TABLE),
        '',
        '### Control, diversity, speed',
        '',
        markdown_table(groups, CONTROL_TABLE),
        '',
        'Control accuracy per conditioned label (30 s rollouts):',
        '',
        control_table(document),
        '',
        *realism_section(document, out_dir, display),
        *claims_section(groups),
    ]
    lines += ['', '## Figures', '', '### Mean joint angle over 70 frames (style of Fig. 2)', '',
              '![mean angle](mean_angle.png)', '', '### Motion energy over 30 s', '',
              '![energy](energy.png)', '']
    for seconds, name in strips:
        lines += [f'### Poses of a {seconds} s generation (style of Fig. 1)', '',
                  f'![{seconds} s poses]({name})', '']
    if animations:
        lines += ['### Animations (10 s generation, real clip in grey)', '']
        lines += [f'- {display(group)}: ![{group}]({name})' for group, name in animations]
    lines += ['', '## Runs', '', '| model | run | source | training steps | seed | code revision | sha256 |',
              '|---|---|---|---|---|---|---|']
    for run in document['runs']:
        info = run.get('checkpoint') or {}
        cells = [info.get(key) for key in ('steps', 'seed', 'code_revision', 'sha256')]
        lines.append(f'| {display(run["group"])} | {run["name"]} | `{run.get("source", "")}` | '
                     + ' | '.join('–' if cell is None else str(cell) for cell in cells) + ' |')
    lines.append('')
    path = out_dir / 'report.md'
    path.write_text('\n'.join(lines))
    return path
