#!/bin/bash
# The equal-budget campaign (docs/tuning.md): every method, the same Optuna budget, the
# tuning family (FAMILY members) x tuning seeds 100000-100003, 2 workers on a sqlite study.
#   PYTHONPATH=<src> bash campaign/run_campaign.sh [METHOD ...]
# Campaign 1: FAMILY=2 OUT=c1 (outputs in campaign/c1/METHOD; its objective had no SLOW/STOP
# penalty: rerun on today's code it is not campaign 1); campaign 2 (the default): FAMILY=3,
# outputs in campaign/c2/METHOD, objective with the SLOW/STOP share penalty. Then
# python campaign/collect.py [1] (campaign/README.md). The "wall" line /usr/bin/time prints
# per method is the wall column of docs/tuning.md's campaign-1 table.
set -u
cd "$(dirname "$0")"
PY=${PY:-python}
BUDGET=${BUDGET:-60}
FAMILY=${FAMILY:-3}
OUT=${OUT:-c2}
mkdir -p "$OUT"
METHODS=${*:-baseline proposed paper ekf-robust mpc pure-pursuit imm+stanley ekf+improved baseline-centre proposed-no-imm proposed-no-ff proposed-no-preview proposed-no-dynamic proposed-no-slipcomp}
for m in $METHODS; do
  tag=${STUDY_TAG:-}
  echo "== $m $(date -u +%FT%TZ)"
  /usr/bin/time -f "$m wall %e s, user %U s, sys %S s (parent only)" \
    $PY -m orchardnav tune --method "$m" --budget "$BUDGET" --seeds 100000-100003 \
      --family "$FAMILY" --workers 2 --storage "sqlite:///$PWD/$OUT/studies.db" \
      --study "tune-$m$tag" --out "$PWD/$OUT/$m$tag" 2>&1
  echo "== $m done $(date -u +%FT%TZ)"
done
