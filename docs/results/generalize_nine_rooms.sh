#!/usr/bin/env bash
# The generalisation protocol on the built-in 19x19 nine-rooms maze with the defaults (8 codes,
# its 8 goals), 5 seeds, two at a time, budget 300 episodes (scratch needs over 100), written
# to docs/results/generalize_nine_rooms.json. Run from the repository root, venv active:
#   bash docs/results/generalize_nine_rooms.sh
set -euo pipefail
out=$(mktemp -d)
for s in 0 1 2 3 4; do
  ihrl generalize grid --maze nine_rooms --codes 8 --budget 300 --seed "$s" \
    --out "$out/seed$s" --no-progress > /dev/null &
  if (( s % 2 == 1 )); then wait; fi
done
wait
python - "$out" <<'PY'
import json, sys
from pathlib import Path
from experiments.rundir import write_json
from experiments.stats import aggregate
runs = [json.loads((d / "generalization.json").read_text()) for d in sorted(Path(sys.argv[1]).iterdir())]
keys = ("zero_shot_win_rate", "median_episodes_to_solve", "solved_within_budget", "final_win_rate")
out = {
    method: {k: aggregate([r["methods"][method][k] for r in runs]) for k in keys}
    for method in runs[0]["methods"]
}
out["n_unseen_goals"] = runs[0]["n_unseen_goals"]
write_json(Path("docs/results/generalize_nine_rooms.json"), out)
PY
rm -rf "$out"
