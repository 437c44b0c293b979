#!/usr/bin/env bash
# The generalisation protocol with the defaults (budget 100) when every training goal lies in
# the start's own room, as a new user might place them: the built-in 19x19 nine rooms, 4
# training goals at the corners of the start room (1,1 1,5 5,1 5,5), 4 codes, 5 seeds, methods
# ihrl, ihrl_uvfa, scratch, scratch_zero; the unseen goals are every other free cell, most of
# them in the eight rooms training never entered; at the adaptation step size of the time
# (--adapt-lr 0: the training's 0.5), also with the opt-in adaptation rules
# (--adapt-explore-beyond-experience --adapt-master-least-tried) for ihrl; and every method but
# ihrl_uvfa adapting at step size 1 (--adapt-lr 1, the default since); each at the goal's
# reward while adapting and the rules of the time (--adapt-goal-reward 1
# --no-adapt-master-least-tried --no-adapt-explore-beyond-experience; 1000 and both rules the
# defaults since); then at step size 1 and the goal's reward 1000: ihrl, scratch and
# scratch_zero, and ihrl with both rules and with each alone. Written to
# docs/results/generalize_clustered.json (and _by_distance.json). Run from the repository root
# with the venv active:
#   bash docs/results/generalize_clustered.sh            # every study
#   bash docs/results/generalize_clustered.sh NAME...    # only these; the file keeps the others
set -euo pipefail
out=$(mktemp -d)
only=" $* " parallel=${IHRL_PARALLEL:-2}
study() {  # name, then the other arguments
  local name=$1; shift
  [[ "$only" == "  " || "$only" == *" $name "* ]] || return 0
  local running=0
  for s in 0 1 2 3 4; do
    ihrl generalize grid --maze nine_rooms --train-goals 1,1 1,5 5,1 5,5 --codes 4 --seed "$s" \
      --adapt-goal-reward 1 --no-adapt-master-least-tried --no-adapt-explore-beyond-experience \
      "$@" --out "$out/$name/seed$s" --no-progress > /dev/null &
    if (( ++running % parallel == 0 )); then wait; fi
  done
  wait
}
study nine_rooms_start_room --methods ihrl ihrl_uvfa scratch scratch_zero --adapt-lr 0
study nine_rooms_start_room_beyond_least_tried --methods ihrl --adapt-lr 0 \
  --adapt-explore-beyond-experience --adapt-master-least-tried
study nine_rooms_start_room_adapt_lr1 --methods ihrl scratch scratch_zero --adapt-lr 1
study nine_rooms_start_room_goal_reward1000 --methods ihrl scratch scratch_zero --adapt-lr 1 \
  --adapt-goal-reward 1000
study nine_rooms_start_room_beyond_least_tried_goal_reward1000 --methods ihrl --adapt-lr 1 \
  --adapt-goal-reward 1000 --adapt-explore-beyond-experience --adapt-master-least-tried
study nine_rooms_start_room_beyond_experience_goal_reward1000 --methods ihrl --adapt-lr 1 \
  --adapt-goal-reward 1000 --adapt-explore-beyond-experience
study nine_rooms_start_room_least_tried_goal_reward1000 --methods ihrl --adapt-lr 1 \
  --adapt-goal-reward 1000 --adapt-master-least-tried
flock /tmp/ihrl-generalize-clustered.lock sh -c "
  python docs/results/merge_studies.py generalization $out docs/results/generalize_clustered.json &&
  python docs/results/merge_studies.py by_distance $out docs/results/generalize_clustered_by_distance.json"
rm -rf "$out"
