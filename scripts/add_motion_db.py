#!/usr/bin/env python3
"""Add (or rebuild) the motion-matching database of a model checkpoint, keeping every other tensor.

The database holds the real train-split frames per label of the data the model
was trained on (the data config stored in the checkpoint, prepared again; the
synthesizer's run-time guards search it). The network weights, seed windows
and all metadata but ``motion_db`` are written back unchanged, so a model's
predictions are bit for bit the same. Re-runnable: an existing database is
replaced by a fresh one built the same way.

    .venv/bin/python scripts/add_motion_db.py                   # the shipped default model
    .venv/bin/python scripts/add_motion_db.py runs/x/model.safetensors [--data config/data/x.yaml]
"""
from __future__ import annotations

import argparse
import sys

from motion_synth_node.checkpoint import default_checkpoint_path, read_container, write_container
from motion_synth_node.data.prepared import prepare_dataset
from motion_synth_node.motion_matching import TENSOR_PREFIX


def add_motion_db(path, data=None) -> dict:
    """Rewrite checkpoint ``path`` with a database from ``data`` (default: its own data config)."""
    tensors, meta = read_container(path)
    config = data or meta.get('data_summary', {}).get('data_config')
    if not config:
        raise SystemExit(f'{path}: the checkpoint stores no data config; pass --data CONFIG')
    dataset = prepare_dataset(config, progress=False)
    if dataset.label_names != meta['label_names']:
        raise SystemExit(f'{path}: the data has labels {dataset.label_names}, '
                         f'the model {meta["label_names"]}')
    db_tensors, meta['motion_db'] = dataset.motion_db.to_tensors()
    kept = {name: value for name, value in tensors.items() if not name.startswith(TENSOR_PREFIX)}
    meta = {key: value for key, value in meta.items() if key not in ('format', 'format_version')}
    write_container(path, {**kept, **db_tensors}, meta)
    return meta['motion_db']


def main(argv=None) -> int:
    """Command line: rewrite one checkpoint; print what was added."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('checkpoint', nargs='?', default=str(default_checkpoint_path()))
    parser.add_argument('--data', help='data config YAML (default: the one stored in the checkpoint)')
    args = parser.parse_args(argv)
    summary = add_motion_db(args.checkpoint, args.data)
    print(f'{args.checkpoint}: motion database of {summary["frames"]} frames in {summary["segments"]} '
          f'segments, {len(summary["label_names"])} labels')
    return 0


if __name__ == '__main__':
    sys.exit(main())
