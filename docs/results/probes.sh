#!/usr/bin/env bash
# Single-setting probes quoted in the README, 5 seeds each (the study mazes with the previous
# grid defaults and other betas, re-select, seeds 5-9 with and without the worker's step-size
# decay, the large built-in mazes and a 21x21 labyrinth that is no built-in with the defaults
# and without the rules that scale them: the discount and the posterior weight),
# written to docs/results/probes.json. Run from the repository root with the venv active:
#   bash docs/results/probes.sh              # every probe
#   bash docs/results/probes.sh NAME...      # only these; the file keeps the others' entries
set -euo pipefail
out=$(mktemp -d)
only=" $* "
probe() {  # name, seeds (N: 0 to N-1; A:B: A to B-1), then `ihrl train grid` arguments
  local name=$1 first=0 end=$2; shift 2
  [[ "$end" == *:* ]] && first=${end%:*} end=${end#*:}
  [[ "$only" == "  " || "$only" == *" $name "* ]] || return 0
  for ((s = first; s < end; s++)); do
    ihrl train grid "$@" --seed "$s" --out "$out/$name/seed$s" --no-progress > /dev/null
  done
}
# the study configs read the moves ahead; these probes predate that and keep the window of the
# last 4 moves they were measured with
behind=(--no-snippet-ahead --window 4)
probe open_8goals_reselect 5 --config open_8goals "${behind[@]}" --code-mode reselect
probe four_rooms_4goals_beta0.01_window1 5 --config four_rooms_4goals "${behind[@]}" --beta 0.01 --window 1
probe four_rooms_8goals_beta0.01_window1 5 --config four_rooms_8goals "${behind[@]}" --beta 0.01 --window 1
probe four_rooms_4goals_beta0.01 5 --config four_rooms_4goals "${behind[@]}" --beta 0.01
probe four_rooms_4goals_beta0.15 5 --config four_rooms_4goals "${behind[@]}" --beta 0.15
probe four_rooms_4goals_beta0.2 5 --config four_rooms_4goals "${behind[@]}" --beta 0.2
probe four_rooms_4goals_beta0.3 5 --config four_rooms_4goals "${behind[@]}" --beta 0.3
probe four_rooms_8goals_beta0.15 5 --config four_rooms_8goals "${behind[@]}" --beta 0.15
probe four_rooms_8goals_beta0.2 5 --config four_rooms_8goals "${behind[@]}" --beta 0.2
probe four_rooms_4goals_seeds5to9 5:10 --config four_rooms_4goals "${behind[@]}"
probe four_rooms_8goals_seeds5to9 5:10 --config four_rooms_8goals "${behind[@]}"
probe four_rooms_4goals_seeds5to9_constant_lr 5:10 --config four_rooms_4goals "${behind[@]}" --worker-lr-decay 1
probe four_rooms_8goals_seeds5to9_constant_lr 5:10 --config four_rooms_8goals "${behind[@]}" --worker-lr-decay 1
# the snippet's alignment and length on four rooms (docs/grid.md, "MI on the study mazes"):
# ahead with windows of 4 and 8 (the configs: 6), behind with 6, seeds 5-9 as the configs are
probe four_rooms_4goals_ahead_window4 5 --config four_rooms_4goals --window 4
probe four_rooms_8goals_ahead_window4 5 --config four_rooms_8goals --window 4
probe four_rooms_4goals_ahead_window8 5 --config four_rooms_4goals --window 8
probe four_rooms_8goals_ahead_window8 5 --config four_rooms_8goals --window 8
probe four_rooms_4goals_behind_window6 5 --config four_rooms_4goals --no-snippet-ahead
probe four_rooms_8goals_behind_window6 5 --config four_rooms_8goals --no-snippet-ahead
probe four_rooms_4goals_seeds5to9_ahead 5:10 --config four_rooms_4goals
probe four_rooms_8goals_seeds5to9_ahead 5:10 --config four_rooms_8goals
# ... and on the large mazes with every other default (a window of 4)
probe nine_rooms_ahead 5 --maze nine_rooms --codes 8 --snippet-ahead
probe sixteen_rooms_ahead 5 --maze sixteen_rooms --codes 8 --snippet-ahead
# the large mazes: the defaults, then without the posterior weight's scaling (beta_horizon 0),
# then the previous defaults (gamma 0.95, beta unscaled)
prev=(--gamma 0.95 --beta-horizon 0)
probe nine_rooms_defaults 5 --maze nine_rooms --codes 8
probe sixteen_rooms_defaults 5 --maze sixteen_rooms --codes 8
probe nine_rooms_beta_horizon0 5 --maze nine_rooms --codes 8 --beta-horizon 0
probe sixteen_rooms_beta_horizon0 5 --maze sixteen_rooms --codes 8 --beta-horizon 0
probe nine_rooms_gamma0.95 5 --maze nine_rooms --codes 8 "${prev[@]}"
probe sixteen_rooms_gamma0.95 5 --maze sixteen_rooms --codes 8 "${prev[@]}"
probe nine_rooms_lr_decay0.2 5 --maze nine_rooms --codes 8 --worker-lr-decay 0.2 "${prev[@]}"
probe sixteen_rooms_lr_decay0.2 5 --maze sixteen_rooms --codes 8 --worker-lr-decay 0.2 "${prev[@]}"
lab4=(--maze docs/results/mazes/labyrinth.txt --train-goals 5,17 13,19 1,14 17,3)
lab8=("${lab4[@]}" 9,3 11,11 3,11 17,13)
probe labyrinth_4goals_defaults 5 "${lab4[@]}" --codes 4
probe labyrinth_8goals_defaults 5 "${lab8[@]}" --codes 8
probe labyrinth_4goals_beta_horizon0 5 "${lab4[@]}" --codes 4 --beta-horizon 0
probe labyrinth_8goals_beta_horizon0 5 "${lab8[@]}" --codes 8 --beta-horizon 0
probe labyrinth_4goals_gamma0.95 5 "${lab4[@]}" --codes 4 "${prev[@]}"
probe labyrinth_8goals_gamma0.95 5 "${lab8[@]}" --codes 8 "${prev[@]}"
probe labyrinth_4goals_gamma0.99 5 "${lab4[@]}" --codes 4 --gamma 0.99 --beta-horizon 0
probe labyrinth_8goals_gamma0.99 5 "${lab8[@]}" --codes 8 --gamma 0.99 --beta-horizon 0
probe labyrinth_8goals_gamma0.99_steps2x 5 "${lab8[@]}" --codes 8 --gamma 0.99 --beta-horizon 0 \
  --steps 42200
probe labyrinth_4goals_beta0 5 "${lab4[@]}" --codes 4 --beta 0 --gamma 0.95
probe labyrinth_8goals_beta0 5 "${lab8[@]}" --codes 8 --beta 0 --gamma 0.95
# parallel invocations merge in turn
flock /tmp/ihrl-probes.lock \
  python docs/results/merge_studies.py training "$out" docs/results/probes.json
rm -rf "$out"
