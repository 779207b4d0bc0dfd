#!/usr/bin/env bash
# The whole comparison of issue 6 in one command: train every model kind (Attention WGAN-GP, WGAN-GP
# without attention, Attention WGAN-GP without skeleton/blend losses, LSTM) over 3 seeds, evaluate them
# with the shipped default and the zero-velocity baseline on the same held-out data, write the report.
#   bash benchmarks/eval_compare.sh                                   # full: 94 min measured on 2 cores (2026-12-24)
#   bash benchmarks/eval_compare.sh config/eval/compare_reduced.yaml  # reduced: quicker (not timed at this revision)
# Extra arguments go to `motion-synth compare` (e.g. --skip-existing to reuse finished runs of the same config).
# Results: OUT/results (results.json/csv), OUT/report/report.md, OUT/compare.json (wall time per step).
set -euo pipefail
cd "$(dirname "$0")/.."
config=${1:-config/eval/compare.yaml}
shift || true
start=$(date +%s)
.venv/bin/motion-synth compare "$config" "$@"
echo "eval_compare: $config finished in $(( $(date +%s) - start )) s"
