#!/usr/bin/env bash
# The adaptation rules on the study mazes: the reproduction's 4-goal configs (open and
# four rooms, 4 codes, budget 100, 5 seeds), ihrl exploring beyond its codes' experience
# without the least-tried master (*_beyond_experience) and with it (*_beyond_least_tried, the
# defaults since: the reproduction, docs/results/reproduce.json, gives the same rows); the
# master alone is docs/results/reproduce_beyond_off.json and neither rule
# docs/results/reproduce_least_tried_off.json. Written to
# docs/results/generalize_study_mazes_rules.json (and _by_distance.json). Run from the
# repository root with the venv active:
#   bash docs/results/generalize_study_mazes_rules.sh
set -euo pipefail
out=$(mktemp -d)
study() {  # name, config, then the other arguments
  local name=$1 config=$2; shift 2
  for s in 0 1 2 3 4; do
    ihrl generalize grid --config "$config" --seed "$s" --methods ihrl \
      --adapt-explore-beyond-experience "$@" --out "$out/$name/seed$s" --no-progress > /dev/null
  done
}
for maze in open four_rooms; do
  study "${maze}_4goals_beyond_experience" "${maze}_4goals" --no-adapt-master-least-tried
  study "${maze}_4goals_beyond_least_tried" "${maze}_4goals"
done
python docs/results/merge_studies.py generalization "$out" \
  docs/results/generalize_study_mazes_rules.json
python docs/results/merge_studies.py by_distance "$out" \
  docs/results/generalize_study_mazes_rules_by_distance.json
rm -rf "$out"
