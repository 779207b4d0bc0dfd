#!/usr/bin/env bash
# siMLPe (model.kind simlpe) and the Attention WGAN-GP recipe on a siMLPe generator, against the shipped
# default and zero-velocity on the same held-out data, with `motion-synth evaluate`; then batch-1 timing
# of siMLPe, the LSTM and the default interleaved in one process (benchmarks/predictor_timing.py).
#   bash benchmarks/simlpe_eval.sh            # trains what runs/ lacks (about 40 min on 2 busy cores)
# Writes benchmarks/simlpe/{results.json,results.csv,summary.md,timing.json}; the LSTM here is a 3-step
# checkpoint of the LSTM baseline's architecture, used for its timing only (timing does not depend on
# the weights); the LSTM's accuracy is the 3-seed row of results/compare/report/report.md.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=.venv/bin
train() {  # train OUT CONFIG [--set ...]: once per output directory
  local out=$1; shift
  [ -f "$out/summary.json" ] || nice -n 10 $bin/motion-synth train "$@" --out "$out" --no-progress --overwrite
}
train runs/simlpe_seed0 config/train/simlpe.yaml
train runs/simlpe_l24_h128_seed0 config/train/simlpe.yaml --set model.simlpe.layers=24 \
  --set model.simlpe.hidden=128 --set training.sample_every=0       # a wider, deeper variant
train runs/lstm_timing config/train/lstm.yaml --set training.steps=3 --set training.sample_every=0
gan=runs/simlpe_wgan_gp_seed0
if [ ! -f $gan/summary.json ]; then
  # the comparison's GAN schedule (2250 steps, 1500 warm-up) with the siMLPe generator; the checkpoint
  # written at step 1500 (end of the supervised warm-up) is kept as warmup_model.safetensors
  train $gan.warmup config/train/attention_wgan_gp.yaml --set model.generator.backbone=simlpe \
    --set training.steps=2250 --set training.warmup_steps=1500 --set training.sample_every=0 \
    --set training.checkpoint_every=250 &
  pid=$!
  until [ -f $gan.warmup/summary.json ] || ! kill -0 $pid 2>/dev/null; do
    step=$(tail -1 $gan.warmup/losses.csv 2>/dev/null | cut -d, -f1)
    if [ "${step:-0}" -gt 1500 ] 2>/dev/null && [ "$step" -lt 1740 ] && [ ! -f $gan.warmup/warmup_model.safetensors ]; then
      cp $gan.warmup/model.safetensors $gan.warmup/warmup_model.safetensors
    fi
    sleep 15
  done
  wait $pid
  mv $gan.warmup $gan
fi
out=benchmarks/simlpe
mkdir -p $out
nice -n 10 $bin/motion-synth evaluate --no-progress --data config/data/pybullet.yaml --out runs/simlpe_eval \
  --checkpoint default=default --checkpoint simlpe=runs/simlpe_seed0/model.safetensors \
  --checkpoint simlpe_l24_h128=runs/simlpe_l24_h128_seed0/model.safetensors \
  --checkpoint simlpe_wgan_gp=$gan/model.safetensors \
  --checkpoint simlpe_wgan_gp_warmup=$gan/warmup_model.safetensors \
  --checkpoint lstm_timing_only=runs/lstm_timing/model.safetensors --baseline zero_velocity
cp runs/simlpe_eval/results.json runs/simlpe_eval/results.csv $out/
nice -n 10 $bin/python benchmarks/predictor_timing.py simlpe=runs/simlpe_seed0/model.safetensors \
  lstm=runs/lstm_timing/model.safetensors default=default simlpe_l24_h128=runs/simlpe_l24_h128_seed0/model.safetensors \
  simlpe_wgan_gp=$gan/model.safetensors \
  --out $out/timing.json
$bin/python benchmarks/simlpe_summary.py $out > $out/summary.md
echo "simlpe_eval: $out/summary.md"
# the realism block of issue 9 (nearest-pose distance, speed / pelvis / seam ratios, recogniser) for
# siMLPe beside the default; the per-group means go to benchmarks/simlpe/realism.json
nice -n 10 $bin/motion-synth evaluate --no-progress --data config/data/pybullet.yaml --out runs/simlpe_realism \
  --recognizer runs/simlpe_eval/recognizer.safetensors --checkpoint default=default \
  --checkpoint simlpe=runs/simlpe_seed0/model.safetensors --baseline zero_velocity
$bin/python -c "
import json; d = json.load(open('runs/simlpe_realism/results.json'))
out = {'command': d['command'], 'groups': {g: {k: round(v['mean'], 4) for k, v in d['groups'][g]['metrics'].items()
       if k.startswith('realism_')} for g in d['groups']}}
open('$out/realism.json', 'w').write(json.dumps(out, indent=1) + '\n')"
