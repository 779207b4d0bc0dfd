"""``motion-synth train CONFIG.yaml [--set key=value ...] [--resume] [--out DIR]``."""
from __future__ import annotations

from pathlib import Path

from motion_synth_node.cli import output_folder


def register(subparsers) -> None:
    """Add the ``train`` subcommand."""
    parser = subparsers.add_parser(
        'train', help='train the Attention WGAN-GP, an ablation or the LSTM baseline',
        description='Train a model from a config (config/train/*.yaml). Writes DIR/model.safetensors '
                    '(load with motion_synth_node.checkpoint.load_predictor), DIR/train_state.safetensors '
                    '(for --resume), DIR/losses.csv, TensorBoard events in DIR/events and sample rollouts '
                    'in DIR/samples. Runs unchanged under `torchrun --nproc_per_node N` (DDP).')
    parser.add_argument('config', metavar='CONFIG.yaml', help='training config')
    parser.add_argument('--set', dest='overrides', action='append', default=[], metavar='KEY=VALUE',
                        help='override a config value (YAML syntax), e.g. training.steps=100; repeatable')
    parser.add_argument('--out', metavar='DIR', type=output_folder,
                        help='output directory (default: runs/<config name>)')
    again = parser.add_mutually_exclusive_group()
    again.add_argument('--resume', action='store_true',
                       help='continue from DIR/train_state.safetensors (same step, optimiser and RNG state)')
    again.add_argument('--overwrite', action='store_true',
                       help='replace a run already in DIR (without it, or --resume, such a DIR is refused)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    parser.set_defaults(func=run_train)


def run_train(args) -> int:
    """Handle ``motion-synth train``."""
    import json

    from motion_synth_node.training.config import load_train_config
    from motion_synth_node.training.distributed import setup_distributed, teardown_distributed
    from motion_synth_node.training.trainer import Trainer, load_dataset

    config = load_train_config(args.config, args.overrides)
    out = Path(args.out) if args.out else Path('runs') / Path(args.config).stem
    context = setup_distributed(config['training']['device'])
    try:
        dataset = load_dataset(config['data'], progress=context.is_main and not args.no_progress)
        trainer = Trainer(config, dataset, out, context, progress=not args.no_progress)
        summary = trainer.run(resume=args.resume, overwrite=args.overwrite)
    except BaseException:
        teardown_distributed(synchronize=False)
        raise
    teardown_distributed()
    if context.is_main:
        print(json.dumps(summary, indent=2))
        print(f'model: {out / "model.safetensors"}')
    return 0
