#!/usr/bin/env bash
# Every committed figure of the shipped default made again, after motion_synth_node/pretrained/default.safetensors
# (or the synthesizer's served path) changed: the checklist of a model swap as one command.
#   bash benchmarks/rerun_default.sh [STEP ...]     # default: every step, in this order
# Steps (each writes the committed file it names; the docs that quote them are updated by hand):
#   realism     benchmarks/realism_default.md/.json   served, bare and real-replay realism rows (~2 min)
#   sources     benchmarks/served_sources.json         where the served horizons come from (~2 min)
#   root_speed  benchmarks/rollout_root_speed_default.json   the bare 30 s rollouts (~1 min)
#   compare     results/compare (results, report)       the comparison, default row included (~95 min on 2 cores:
#               18 trainings; with COMPARE_OUT holding finished runs, --skip-existing reuses them: ~10 min)
#   continuity  benchmarks/node_continuity.json        seams of the synthesizer fed the walk (~1 min; quiet machine)
#   bag         benchmarks/bag_replay.json             bag eval and the live node on a replayed bag (~5 min; quiet)
#   own_mocap   OUT_OWN/summary.json                   the default's recipe on the own capture (as long as the
#               recipe's training; its numbers go to benchmarks/own_mocap.json/.md by hand)
#   demo        out/demo/summary.json                  `make demo` (its realism is quoted in docs/node.md)
# Environment: RECOGNIZER (the realism recogniser; trained and saved there when absent, default
# out/realism_recognizer.safetensors), COMPARE_OUT (where compare trains, default out/compare), OUT_OWN
# (default out/own_mocap_default). The slow test (`make test-slow`) retrains the default from its recipe and
# checks the shipped file's numbers: run it too after a swap.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=.venv/bin
recognizer=${RECOGNIZER:-out/realism_recognizer.safetensors}
compare_out=${COMPARE_OUT:-out/compare}
own_out=${OUT_OWN:-out/own_mocap_default}
steps=("$@")
[ ${#steps[@]} -gt 0 ] || steps=(realism sources root_speed compare continuity bag own_mocap demo)

recipe() {  # the shipped recipe's training.KEY (config/train/default.yaml)
    "$bin/python" -c "import sys, yaml; print(yaml.safe_load(open('config/train/default.yaml'))['training'][sys.argv[1]])" "$1"
}

for step in "${steps[@]}"; do
    start=$(date +%s)
    echo "== rerun_default: $step"
    case $step in
        realism)
            mkdir -p "$(dirname "$recognizer")"
            nice -n 10 "$bin/python" benchmarks/realism_shipped.py --variant bare:motion_matching=false \
                --recognizer "$recognizer" --out benchmarks/realism_default ;;
        sources)
            nice -n 10 "$bin/python" benchmarks/served_sources.py benchmarks/served_sources.json --horizons 60 \
                --variant pose60:max_pose_distance_m=0.06 ;;
        root_speed)
            "$bin/python" benchmarks/rollout_root_speed.py default --out benchmarks/rollout_root_speed_default.json ;;
        compare)
            "$bin/motion-synth" compare config/eval/compare.yaml --out "$compare_out" --skip-existing
            mkdir -p results/compare/results results/compare/report
            cp "$compare_out"/results/{results.json,results.csv,realism.csv,runs.csv} results/compare/results/
            cp -r "$compare_out"/report/. results/compare/report/
            cp "$compare_out"/compare.json results/compare/ ;;
        continuity)
            "$bin/python" benchmarks/node_continuity.py ;;
        bag)
            nice -n 10 "$bin/python" benchmarks/bag_replay.py --out benchmarks/bag_replay.json ;;
        own_mocap)
            CONFIG=config/train/default.yaml STEPS=$(recipe steps) WARMUP=$(recipe warmup_steps) \
                bash benchmarks/own_mocap.sh "$own_out" --set training.seed="$(recipe seed)" ;;
        demo)
            make demo ;;
        *)
            echo "rerun_default: unknown step '$step' (realism sources root_speed compare continuity bag" \
                 "own_mocap demo)" >&2
            exit 2 ;;
    esac
    echo "== rerun_default: $step done in $(( $(date +%s) - start )) s"
done
