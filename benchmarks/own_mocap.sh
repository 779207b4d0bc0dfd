#!/usr/bin/env bash
# The shipped recipe on an "own capture" (issue 9, deliverable 5): another skeleton, one label, long takes.
#   bash benchmarks/own_mocap.sh [OUT] [--set KEY=VALUE ...]   # default OUT=out/own_mocap; ~35 min on 2 cores
#   (extra --set options go to the training, e.g. the levers of benchmarks/issue9_travel_blind.md)
#   CONFIG=config/train/simlpe.yaml STEPS=3000 WARMUP=3000 bash benchmarks/own_mocap.sh OUT   # another recipe
# 1. make the long BVH takes (data/own_mocap/walk_01.bvh 90 s, walk_02.bvh 70 s; 20 joints, cm, y-up, 60 fps)
# 2. prepare them with config/data/own_mocap_walk.yaml (walk_02 held out as test, val cut by time)
# 3. train the shipped default recipe, config/train/default.yaml (or CONFIG), shortened (STEPS/WARMUP, default 450/350),
#    nice'd, 1 thread (the checkpoint is OUT/gan/model.safetensors whatever the recipe)
# 4. evaluate it and the zero-velocity baseline on the held-out take (default evaluation config)
# Writes OUT/results/results.json and OUT/summary.json (the numbers benchmarks/own_mocap.md quotes).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-out/own_mocap}
shift $(( $# > 0 ? 1 : 0 ))
steps=${STEPS:-450}
warmup=${WARMUP:-350}
config=${CONFIG:-config/train/default.yaml}
bin=.venv/bin
start=$(date +%s)
"$bin/python" benchmarks/own_mocap_capture.py --out data/own_mocap
"$bin/motion-synth" data prepare config/data/own_mocap_walk.yaml --out "$out/prepared" --no-progress
nice -n 10 "$bin/motion-synth" train "$config" --out "$out/gan" --no-progress --overwrite \
    --set data="$(realpath "$out/prepared")" --set training.steps="$steps" --set training.warmup_steps="$warmup" \
    --set training.sample_every=0 "$@"
nice -n 10 "$bin/motion-synth" evaluate --checkpoint "gan=$out/gan/model.safetensors" --baseline zero_velocity \
    --data config/data/own_mocap_walk.yaml --set 'recognizer={steps: 100, ensemble: 1}' --out "$out/results" --no-progress
"$bin/python" - "$out" <<'PY'
import json, sys
from pathlib import Path
out = Path(sys.argv[1])
groups = json.loads((out / 'results' / 'results.json').read_text())['groups']
keys = [k for k in next(iter(groups.values()))['metrics'] if k.startswith(('mpjpe_mm@', 'energy_ratio@'))]
summary = {group: {k: groups[group]['metrics'][k]['mean'] for k in keys} for group in groups}
(out / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
print(json.dumps(summary, indent=2))
PY
echo "own_mocap: finished in $(( $(date +%s) - start )) s (load average: $(cut -d' ' -f1-3 /proc/loadavg))"
