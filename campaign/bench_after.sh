#!/bin/bash
# After paper's and imm+stanley's tunes: collect tuned.toml, then benchmark paper with it.
cd "$(dirname "$0")/.."
while kill -0 29233 2>/dev/null || kill -0 30528 2>/dev/null; do sleep 10; done
/work/main/.venv/bin/python campaign/collect.py > campaign/table.md
echo "== benchmark paper $(date -u +%FT%TZ)"
PYTHONPATH=$PWD/src /usr/bin/time -f "benchmark paper wall %e s, user %U s" /work/main/.venv/bin/python -m orchardnav benchmark paper --jobs 2 --out campaign/bench-paper --json > campaign/bench-paper.json
echo "== done $(date -u +%FT%TZ)"
