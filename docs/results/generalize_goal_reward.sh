#!/usr/bin/env bash
# The generalisation protocol on the two study mazes as `ihrl reproduce` runs it (the 4-goal
# configs, budget 100, every method, 5 seeds) with the unseen goal's reward while adapting
# raised from 1 to 1000 (--adapt-goal-reward 1000, opt-in): a path found once then outweighs
# the workers' optimistic untried moves (1). The same at 1 is `ihrl reproduce`'s table.
# Written to docs/results/generalize_goal_reward.json (and _by_distance.json). Run from the
# repository root with the venv active:
#   bash docs/results/generalize_goal_reward.sh            # every study
#   bash docs/results/generalize_goal_reward.sh NAME...    # only these; the file keeps the others
set -euo pipefail
out=$(mktemp -d)
only=" $* " parallel=${IHRL_PARALLEL:-2}
study() {  # name, config, then the other arguments
  local name=$1 config=$2; shift 2
  [[ "$only" == "  " || "$only" == *" $name "* ]] || return 0
  local running=0
  for s in 0 1 2 3 4; do
    ihrl generalize grid --config "$config" --seed "$s" --budget 100 "$@" \
      --out "$out/$name/seed$s" --no-progress > /dev/null &
    if (( ++running % parallel == 0 )); then wait; fi
  done
  wait
}
study open_4goals_goal_reward1000 open_4goals --adapt-goal-reward 1000
study four_rooms_4goals_goal_reward1000 four_rooms_4goals --adapt-goal-reward 1000
flock /tmp/ihrl-generalize-goal-reward.lock sh -c "
  python docs/results/merge_studies.py generalization $out docs/results/generalize_goal_reward.json &&
  python docs/results/merge_studies.py by_distance $out docs/results/generalize_goal_reward_by_distance.json"
rm -rf "$out"
