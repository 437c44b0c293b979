#!/usr/bin/env bash
# The generalisation protocol on the built-in 19x19 nine-rooms maze with the defaults (8 codes,
# its 8 goals), 5 seeds, budget 300 episodes, written to docs/results/generalize_nine_rooms.json,
# one entry per study: every method (nine_rooms); the same without the adaptation's backward
# sweep and count bonus (the previous defaults, nine_rooms_no_sweep_bonus), and, also without
# them, ihrl and scratch adapting at step size 1 (nine_rooms_adapt_lr1). Run from the
# repository root with the venv active:
#   bash docs/results/generalize_nine_rooms.sh            # every study
#   bash docs/results/generalize_nine_rooms.sh NAME...    # only these; the file keeps the others
set -euo pipefail
out=$(mktemp -d)
only=" $* "
study() {  # name, then the other arguments; two seeds at a time
  local name=$1; shift
  [[ "$only" == "  " || "$only" == *" $name "* ]] || return 0
  for s in 0 1 2 3 4; do
    ihrl generalize grid --maze nine_rooms --codes 8 --budget 300 --seed "$s" "$@" \
      --out "$out/$name/seed$s" --no-progress > /dev/null &
    if (( s % 2 == 1 )); then wait; fi
  done
  wait
}
off=(--no-adapt-backward-sweep --adapt-count-bonus 0)
study nine_rooms
study nine_rooms_no_sweep_bonus "${off[@]}"
study nine_rooms_adapt_lr1 --methods ihrl scratch --adapt-lr 1 "${off[@]}"
# parallel invocations merge in turn
flock /tmp/ihrl-generalize-nine.lock \
  python docs/results/merge_studies.py generalization "$out" docs/results/generalize_nine_rooms.json
rm -rf "$out"
