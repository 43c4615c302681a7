#!/bin/bash
# The equal-budget campaign (docs/tuning.md): every method, the same Optuna budget, the
# tuning family (2 members) x tuning seeds 100000-100003, 2 workers on a sqlite study.
#   PYTHONPATH=<src> bash campaign/run_campaign.sh [METHOD ...]
set -u
cd "$(dirname "$0")"
PY=${PY:-python}
BUDGET=${BUDGET:-60}
METHODS=${*:-baseline proposed paper ekf-robust imm+stanley ekf+improved mpc pure-pursuit baseline-centre proposed-no-imm proposed-no-ff proposed-no-preview proposed-no-dynamic proposed-no-slipcomp}
for m in $METHODS; do
  tag=${STUDY_TAG:-}
  echo "== $m $(date -u +%FT%TZ)"
  /usr/bin/time -f "$m wall %e s, user %U s, sys %S s (parent only)" \
    $PY -m orchardnav tune --method "$m" --budget "$BUDGET" --seeds 100000-100003 \
      --family 2 --workers 2 --storage "sqlite:///$PWD/studies.db" --study "tune-$m$tag" \
      --out "$PWD/$m$tag" 2>&1
  echo "== $m done $(date -u +%FT%TZ)"
done
