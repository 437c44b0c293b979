#!/usr/bin/env bash
# Every study pins --adapt-lr 0 (the training's worker step size, 0.5), --adapt-goal-reward 1,
# --no-adapt-master-least-tried and --no-adapt-explore-beyond-experience, the defaults when they
# ran (later commits made 1, 1000 and both rules the defaults; a study that names another value
# overrides the pin).
# The generalisation protocol with the defaults (budget 100) on two unseen mazes of long
# shared corridors, 4 training goals, 5 seeds, methods ihrl, ihrl_uvfa, scratch, scratch_zero:
# the 21x21 labyrinth and the 25x25 depth-first maze (docs/results/mazes/); for contrast, an
# open 19x19 cave of pillars (cave19.txt, goals drawn at random as a new user might). The same
# without the adaptation's backward sweep and count bonus (the previous defaults), and with
# them off: plain ihrl with the adapting master's previous optimistic start, ihrl and scratch
# adapting at step size 1; and every method at the defaults since (step size 1, the goal's
# reward 1000, the least-tried master: *_least_tried_goal_reward1000), with ihrl also exploring
# beyond its codes' experience (*_beyond_least_tried_goal_reward1000, the defaults since).
# Written to
# docs/results/generalize_long_mazes.json (by the goals' distance from the start, for the
# studies run since that was added: _by_distance.json). Run from the repository root with the
# venv active:
#   bash docs/results/generalize_long_mazes.sh            # every study
#   bash docs/results/generalize_long_mazes.sh NAME...    # only these; the file keeps the others
set -euo pipefail
out=$(mktemp -d)
only=" $* "
study() {  # name, maze file, "other arguments", then the training goals
  local name=$1 maze=$2 other=$3; shift 3
  [[ "$only" == "  " || "$only" == *" $name "* ]] || return 0
  for s in 0 1 2 3 4; do
    # shellcheck disable=SC2086  # $other holds several arguments
    ihrl generalize grid --maze "$maze" --train-goals "$@" --codes $# --seed "$s" --adapt-lr 0 \
      --adapt-goal-reward 1 --no-adapt-master-least-tried --no-adapt-explore-beyond-experience \
      $other --out "$out/$name/seed$s" --no-progress > /dev/null
  done
}
lab=(docs/results/mazes/labyrinth.txt) dfs=(docs/results/mazes/dfs25.txt)
all="--methods ihrl ihrl_uvfa scratch scratch_zero"
study labyrinth_4goals "${lab[@]}" "$all" 5,17 13,19 1,14 17,3
study dfs25_4goals "${dfs[@]}" "$all" 6,9 21,20 19,23 5,6
study cave19_4goals docs/results/mazes/cave19.txt "$all" 13,14 9,7 17,2 8,13
# without the backward sweep and the count bonus (the previous round's defaults)
off="--no-adapt-backward-sweep --adapt-count-bonus 0" three="--methods ihrl ihrl_uvfa scratch"
study labyrinth_4goals_no_sweep_bonus "${lab[@]}" "$three $off" 5,17 13,19 1,14 17,3
study dfs25_4goals_no_sweep_bonus "${dfs[@]}" "$three $off" 6,9 21,20 19,23 5,6
study cave19_4goals_no_sweep_bonus docs/results/mazes/cave19.txt "$three $off" 13,14 9,7 17,2 8,13
# without them: the adapting master at the training's optimistic start (the previous protocol)
opt="--methods ihrl --adapt-master-init 1 $off"
study labyrinth_4goals_adapt_optimistic "${lab[@]}" "$opt" 5,17 13,19 1,14 17,3
study dfs25_4goals_adapt_optimistic "${dfs[@]}" "$opt" 6,9 21,20 19,23 5,6
# without them: every method's worker adapting at step size 1 instead of the training's 0.5
lr1="--methods ihrl scratch --adapt-lr 1 $off"
study labyrinth_4goals_adapt_lr1 "${lab[@]}" "$lr1" 5,17 13,19 1,14 17,3
study dfs25_4goals_adapt_lr1 "${dfs[@]}" "$lr1" 6,9 21,20 19,23 5,6
study cave19_4goals_adapt_lr1 docs/results/mazes/cave19.txt "$lr1" 13,14 9,7 17,2 8,13
# step size 1, the goal's reward 1000, the least-tried master
protocol="--adapt-lr 1 --adapt-goal-reward 1000 --adapt-master-least-tried"
now="$all $protocol"
study labyrinth_4goals_least_tried_goal_reward1000 "${lab[@]}" "$now" 5,17 13,19 1,14 17,3
study dfs25_4goals_least_tried_goal_reward1000 "${dfs[@]}" "$now" 6,9 21,20 19,23 5,6
study cave19_4goals_least_tried_goal_reward1000 docs/results/mazes/cave19.txt "$now" \
  13,14 9,7 17,2 8,13
# and ihrl exploring beyond its codes' experience as well
beyond="--methods ihrl $protocol --adapt-explore-beyond-experience"
study labyrinth_4goals_beyond_least_tried_goal_reward1000 "${lab[@]}" "$beyond" \
  5,17 13,19 1,14 17,3
study dfs25_4goals_beyond_least_tried_goal_reward1000 "${dfs[@]}" "$beyond" 6,9 21,20 19,23 5,6
study cave19_4goals_beyond_least_tried_goal_reward1000 docs/results/mazes/cave19.txt "$beyond" \
  13,14 9,7 17,2 8,13
# parallel invocations merge in turn
flock /tmp/ihrl-generalize-long.lock sh -c "
  python docs/results/merge_studies.py generalization $out docs/results/generalize_long_mazes.json &&
  python docs/results/merge_studies.py by_distance $out \
    docs/results/generalize_long_mazes_by_distance.json"
rm -rf "$out"
