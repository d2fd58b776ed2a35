#!/bin/bash
# A second hint round for hcrmp, one cell: what `bench learn --methods hcrmp --hint-rounds 2` runs, from a
# finished first round. Used on version 6's seed-0 checkpoints of benchmarks/learn-v6/hcrmp-all-cells/
# (its home holds them), 5 to 7 cells side by side on the 2-core machine (27 and about 55 min per batch).
# Usage: run.sh HOME SCENARIO DENSITY ROUND1_CHECKPOINT_ID OUT_PREFIX
set -euo pipefail
home=$1 scenario=$2 density=$3 round1=$4 out=$5
hints=$(hcrmp-data --home "$home" gen-hints --top-up "$round1" --json | python3 -c 'import json,sys; print(json.load(sys.stdin)["artifact"])')
hcrmp-data --home "$home" train --method hcrmp --scenario "$scenario" --density "$density" --hints "$hints" \
  --steps 150000 --seed 0 --set scm.preseed=true --json > "$out.train.json"
checkpoint=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["artifact"])' "$out.train.json")
hcrmp-data --home "$home" eval --checkpoint "$checkpoint" --episodes 50 --json > "$out.eval.json"
