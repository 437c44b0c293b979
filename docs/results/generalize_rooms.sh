#!/usr/bin/env bash
# Every study pins --adapt-lr 0 (the training's worker step size, 0.5), --adapt-goal-reward 1,
# --no-adapt-master-least-tried and --no-adapt-explore-beyond-experience, the defaults when they
# ran (later commits made 1, 1000 and both rules the defaults; a study that names another value
# overrides the pin).
# The generalisation protocol on mazes of rooms with the defaults (8 codes, 8 goals), 5 seeds,
# budget 300 episodes, written to docs/results/generalize_rooms.json, one entry per study:
# every method on the built-in 19x19 nine rooms (nine_rooms) and 25x25 sixteen rooms
# (sixteen_rooms), and ihrl, ihrl_uvfa and scratch on a 31x31 maze of 36 rooms that is no
# built-in (docs/results/mazes/rooms36.txt, its G cells the goals; rooms36); on nine rooms
# also the same without the adaptation's backward sweep and count bonus (the previous
# defaults, nine_rooms_no_sweep_bonus) and, also without them, ihrl and scratch adapting at
# step size 1 (nine_rooms_adapt_lr1); the hierarchy with the bonus's counts shared by every
# code (*_shared_counts); the hierarchy exploring only beyond its codes' experience
# (*_beyond_experience), and with a master that tries the least tried code first
# (*_beyond_least_tried); at the adaptation step size 1, the default since, with the bonus
# and sweep (nine_rooms_step_size1, every method; sixteen_rooms_adapt_lr1, rooms36_adapt_lr1)
# and with both opt-in rules (rooms36_beyond_least_tried_lr1); with the goal's reward 1000
# while adapting, the default since (nine_rooms_goal_reward1000, every method;
# sixteen_rooms_goal_reward1000, rooms36_goal_reward1000,
# rooms36_beyond_least_tried_goal_reward1000), also with both opt-in rules on nine and sixteen
# rooms (nine_rooms_beyond_least_tried_goal_reward1000,
# sixteen_rooms_beyond_least_tried_goal_reward1000) and each rule alone on the 36 rooms
# (rooms36_beyond_experience_goal_reward1000, rooms36_least_tried_goal_reward1000)
# and on nine and sixteen rooms (MAZE_beyond_experience_goal_reward1000,
# MAZE_least_tried_goal_reward1000);
# also, by the goals' distance from the start, the share solved and the
# median stable solve (docs/results/generalize_rooms_by_distance.json, for the studies run
# since it was added). Run from the repository root with the venv active:
#   bash docs/results/generalize_rooms.sh            # every study
#   bash docs/results/generalize_rooms.sh NAME...    # only these; the file keeps the others
# IHRL_SEEDS="0" runs only these seeds (default 0 1 2 3 4); IHRL_PARALLEL=1 one seed at a
# time (default 2).
set -euo pipefail
out=$(mktemp -d)
only=" $* " parallel=${IHRL_PARALLEL:-2} seeds=${IHRL_SEEDS:-0 1 2 3 4}
study() {  # name, maze, then the other arguments
  local name=$1 maze=$2; shift 2
  [[ "$only" == "  " || "$only" == *" $name "* ]] || return 0
  local running=0
  for s in $seeds; do
    ihrl generalize grid --maze "$maze" --codes 8 --budget 300 --seed "$s" --adapt-lr 0 \
      --adapt-goal-reward 1 --no-adapt-master-least-tried --no-adapt-explore-beyond-experience \
      "$@" \
      --out "$out/$name/seed$s" --no-progress > /dev/null &
    if (( ++running % parallel == 0 )); then wait; fi
  done
  wait
}
off=(--no-adapt-backward-sweep --adapt-count-bonus 0)
study nine_rooms nine_rooms
study nine_rooms_no_sweep_bonus nine_rooms "${off[@]}"
study nine_rooms_adapt_lr1 nine_rooms --methods ihrl scratch --adapt-lr 1 "${off[@]}"
study sixteen_rooms sixteen_rooms
hierarchy=(--methods ihrl ihrl_uvfa)
study sixteen_rooms_shared_counts sixteen_rooms "${hierarchy[@]}" --adapt-shared-counts
rooms36=docs/results/mazes/rooms36.txt
study rooms36 "$rooms36" --methods ihrl ihrl_uvfa scratch
study rooms36_shared_counts "$rooms36" "${hierarchy[@]}" --adapt-shared-counts
beyond=(--adapt-explore-beyond-experience)
study sixteen_rooms_beyond_experience sixteen_rooms "${hierarchy[@]}" "${beyond[@]}"
study sixteen_rooms_beyond_least_tried sixteen_rooms "${hierarchy[@]}" "${beyond[@]}" \
  --adapt-master-least-tried
study rooms36_beyond_least_tried "$rooms36" "${hierarchy[@]}" "${beyond[@]}" \
  --adapt-master-least-tried
# parallel invocations merge in turn
lr1=(--adapt-lr 1)  # the default since; the studies above ran at 0.5
study nine_rooms_step_size1 nine_rooms "${lr1[@]}"
study sixteen_rooms_adapt_lr1 sixteen_rooms --methods ihrl scratch scratch_zero "${lr1[@]}"
study rooms36_adapt_lr1 "$rooms36" --methods ihrl scratch "${lr1[@]}"
study rooms36_beyond_least_tried_lr1 "$rooms36" --methods ihrl "${beyond[@]}" \
  --adapt-master-least-tried "${lr1[@]}"
reward=(--adapt-goal-reward 1000)  # the default since: a path found outweighs the optimism
study nine_rooms_goal_reward1000 nine_rooms "${lr1[@]}" "${reward[@]}"
study sixteen_rooms_goal_reward1000 sixteen_rooms --methods ihrl scratch scratch_zero \
  "${lr1[@]}" "${reward[@]}"
study rooms36_goal_reward1000 "$rooms36" --methods ihrl scratch "${lr1[@]}" "${reward[@]}"
study rooms36_beyond_least_tried_goal_reward1000 "$rooms36" --methods ihrl "${beyond[@]}" \
  --adapt-master-least-tried "${lr1[@]}" "${reward[@]}"
study nine_rooms_beyond_least_tried_goal_reward1000 nine_rooms --methods ihrl "${beyond[@]}" \
  --adapt-master-least-tried "${lr1[@]}" "${reward[@]}"
study sixteen_rooms_beyond_least_tried_goal_reward1000 sixteen_rooms --methods ihrl \
  "${beyond[@]}" --adapt-master-least-tried "${lr1[@]}" "${reward[@]}"
study rooms36_beyond_experience_goal_reward1000 "$rooms36" --methods ihrl "${beyond[@]}" \
  "${lr1[@]}" "${reward[@]}"
study rooms36_least_tried_goal_reward1000 "$rooms36" --methods ihrl --adapt-master-least-tried \
  "${lr1[@]}" "${reward[@]}"
for maze in nine_rooms sixteen_rooms; do
  study "${maze}_beyond_experience_goal_reward1000" "$maze" --methods ihrl "${beyond[@]}" \
    "${lr1[@]}" "${reward[@]}"
  study "${maze}_least_tried_goal_reward1000" "$maze" --methods ihrl --adapt-master-least-tried \
    "${lr1[@]}" "${reward[@]}"
done
flock /tmp/ihrl-generalize-rooms.lock sh -c "
  python docs/results/merge_studies.py generalization $out docs/results/generalize_rooms.json &&
  python docs/results/merge_studies.py by_distance $out docs/results/generalize_rooms_by_distance.json"
rm -rf "$out"
