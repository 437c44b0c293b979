#!/usr/bin/env bash
# The hand's levers, one at a time, on flat SAC + HER (seed 0, 50k env steps each, about 4
# minutes a row on one core), written to docs/results/hand_ablation.json. Each row adds one
# lever to the row above; the last two are the shipped configs. Run from the repository root
# with the venv active:
#   bash docs/results/hand_ablation.sh              # every row
#   bash docs/results/hand_ablation.sh NAME...      # only these; the file keeps the others
set -euo pipefail
out=$(mktemp -d)
only=" $* "
row() {  # name, then `ihrl train hand` arguments
  local name=$1; shift
  [[ "$only" == "  " || "$only" == *" $name "* ]] || return 0
  ihrl train hand --method flat_her --seed 0 --steps 50000 --eval-every 10000 "$@" \
    --out "$out/$name" --no-progress > /dev/null
}
row 1_sparse --config hand_4goals
row 2_dense_metres --config hand_dense_4goals --dense-scale 1 --no-standardize-inputs --gamma 0.99
row 3_dense_radii --config hand_dense_4goals --no-standardize-inputs --gamma 0.99
row 4_standardized --config hand_dense_4goals --gamma 0.99
row 5_gamma_0.9 --config hand_dense_4goals
row 6_tqc --config hand_dense_tqc_4goals
# one update-cost lever each on top of hand_dense_4goals (row 5): update-to-data 1 instead of
# 0.5, batch 256 instead of 128, 256 x 256 networks instead of 64 x 64, 8 relabelled goals per
# transition instead of 4
row 7_utd_1 --config hand_dense_4goals --train-freq 1
row 8_batch_256 --config hand_dense_4goals --batch-size 256
row 9_width_256 --config hand_dense_4goals --net-arch 256 256
row 10_her_goals_8 --config hand_dense_4goals --her-goals 8
# the HER paper's action penalty (1.0, there on the actor's loss; here on the reward)
row 11_action_penalty_1 --config hand_dense_4goals --action-penalty 1
python - "$out" <<'PY'
import json, sys
from pathlib import Path
from experiments.rundir import write_json
results = Path("docs/results/hand_ablation.json")
out = json.loads(results.read_text()) if results.exists() else {}
for run in sorted(Path(sys.argv[1]).iterdir()):
    summary = json.loads((run / "metrics.json").read_text())
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    config = json.loads((run / "config.json").read_text())
    out[run.name] = {
        "changed": {
            k: config[k]
            for k in ("algo", "reward", "dense_scale", "standardize_inputs", "gamma",
                      "train_freq", "batch_size", "net_arch", "her_goals", "action_penalty")
        },
        "train_win_rate": summary["train_win_rate"],
        "best_train_win_rate": max(r["win_rate"] for r in rows),
        "steps_to_train_success_0_9": summary["steps_to_train_success_0_9"],
        "last_train_return_env": rows[-1]["train_return_env"],
        "wall_clock_s": summary["wall_clock_s"],
    }
write_json(results, dict(sorted(out.items())))
PY
rm -rf "$out"
