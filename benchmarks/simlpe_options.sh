#!/usr/bin/env bash
# siMLPe options against the held-out MPJPE of the LSTM baseline (issue 9: "no worse than the LSTM at
# every horizon"): each variant of config/train/simlpe.yaml trained once (seed 0), then
# `motion-synth evaluate` with the realism block and the long rollouts cut down (MPJPE is computed on the
# same 74 held-out windows as the full evaluation: the base row reproduces benchmarks/simlpe/summary.md).
#   bash benchmarks/simlpe_options.sh [RUNS]    # RUNS=runs/simlpe_options; ~40 min on 2 idle cores
# Prints one row per variant (MPJPE at 80/160/320/400/560/1000 ms, energy ratio at 10 s, training wall s)
# and writes RUNS/rows.txt.
set -uo pipefail
cd "$(dirname "$0")/.."
runs=${1:-runs/simlpe_options}
mkdir -p "$runs"
config=config/train/simlpe.yaml
recognizer=$runs/recognizer.safetensors          # trained by the first evaluate, reused by the others
variant() {  # variant NAME [--set KEY=VALUE ...]
  local name=$1; shift
  local out=$runs/$name
  [ -f "$out/summary.json" ] || nice -n 5 .venv/bin/motion-synth train $config "$@" \
    --set training.sample_every=0 --set training.checkpoint_every=100000 --out "$out" --no-progress --overwrite \
    > "$out.log" 2>&1
  .venv/bin/motion-synth evaluate --no-progress --data config/data/pybullet.yaml --out "$out/eval" \
    --checkpoint "$name=$out/model.safetensors" --recognizer "$recognizer" --set realism.enabled=false \
    --set 'long_seconds=[1, 10]' --set long_seeds_per_label=1 --set switch_targets_per_label=1 \
    --set diversity_windows=4 --set timing_calls=2 > "$out.eval.log" 2>&1
  .venv/bin/python - "$out" "$name" <<'PY' | tee -a "$runs/rows.txt"
import json, sys
out, name = sys.argv[1:]
metrics = next(iter(json.load(open(f'{out}/eval/results.json'))['groups'].values()))['metrics']
wall = json.load(open(f'{out}/summary.json'))['wall_s']
mpjpe = ' | '.join(f"{metrics[k]['mean']:.1f}" for k in metrics if k.startswith('mpjpe_mm@'))
print(f"| {name} | {mpjpe} | {metrics['energy_ratio@10s']['mean']:.2f} | {wall:.0f} |")
PY
}
: > "$runs/rows.txt"
variant base
variant steps_8000 --set training.steps=8000
variant time_warp --set data="$PWD/config/data/pybullet_augment.yaml"
variant chunk_10 --set model.simlpe.chunk_frames=10
variant channel_mixing --set model.simlpe.channel_mixing=true
variant channel_mixing_h128 --set model.simlpe.channel_mixing=true --set model.simlpe.hidden=128
variant channel_mixing_chunk_10 --set model.simlpe.channel_mixing=true --set model.simlpe.chunk_frames=10
variant mse --set loss.distance=squared --set loss.reconstruction=100 --set loss.velocity=0
variant chunk_10_mse --set model.simlpe.chunk_frames=10 --set loss.distance=squared \
  --set loss.reconstruction=100 --set loss.velocity=100
for seed in 0 1 2; do
  variant turn_seed$seed --set model.simlpe.prior=turn --set training.seed=$seed
  variant turn_8000_seed$seed --set model.simlpe.prior=turn --set training.steps=8000 --set training.seed=$seed
done
variant turn_channel_mixing --set model.simlpe.prior=turn --set model.simlpe.channel_mixing=true
