#!/bin/bash
# `benchmark paper` with campaign 1's values (docs/benchmark.md, docs/tuning.md); the run in
# campaign/bench-paper/ had them as packaged defaults, which is the same.
#   bash campaign/bench_after.sh          (PY=... to choose the interpreter)
set -eu
cd "$(dirname "$0")/.."
PY=${PY:-python}
$PY -m orchardnav benchmark paper --jobs 2 --methods-file campaign/tuned-1.toml \
    --out campaign/bench-paper
$PY campaign/bench_table.py campaign/bench-paper/benchmark.json
