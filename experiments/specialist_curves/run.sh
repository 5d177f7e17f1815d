#!/usr/bin/env bash
# Learning curves of plain vs residual DroQ, one CPU core per run, the methods of one song side by side.
# Every method is recipes/specialist_residual_droq_cpu.yaml with field flags (`specialist train ... --key=value`):
#   residual                   the recipe as it is: the IK prior, residual scale 0.1
#   residual003                --residual.scale=0.03: PianoMime's residual scale
#   residual_lift              --residual.prior_options.lift_wrong=true: the prior with IKConfig.lift_wrong (a free
#                              finger on a key the goal holds up is lifted)
#   residual_lift_narrow       residual_lift plus --residual.warmup=prior --droq.log_std_max=-1.6: the warm-up plays
#                              the prior and the exploration std stays at most 0.2 (before the tanh), so the mean
#                              action that is evaluated is what was explored
#   residual_lift_penalty      residual_lift plus --residual.penalty=0.5: each reward loses 0.5 x the residual's
#                              mean square (in units of its bound), so a correction must pay for itself
#   residual_lift_nocollision  residual_lift plus --env.collision_weight=0 (not RP1M's reward): what the residual
#                              learns without the hand-hand contact term
#   residual_lift_rand         residual_lift plus --env.randomize_hand_positions=true: train from robopianist's random
#                              hand offsets, the starts EVAL_EPISODES>1 evaluates on
#   residual_lift_utd1         residual_lift plus --droq.update_interval=1: RoboPianist's UTD 1 (twice RP1M's updates)
#   residual_lift_utd025       residual_lift plus --droq.update_interval=4: half RP1M's updates
#   residual_lift_tau05        residual_lift plus --droq.tau=0.05: the target rate RP1M's Table 4 prints
#   residual_lift_actor1e4     residual_lift plus --droq.actor_lr=1e-4: a third of the actor's step size
#   residual_lift_avg          residual_lift plus --droq.policy_average_rate=0.001: evaluate (and save) a polyak average
#                              of the actor over about 1000 updates; exploration unchanged
#   plain                      --residual=null --droq.replay_size=50000: RP1M's DroQ on the same CPU budget (a replay
#                              never evicts before it is full, so up to 50k steps it acts as any larger one)
# EVAL_EPISODES=N (N > 1) evaluates each point as the mean of N episodes with robopianist's
# randomize_hand_positions (--eval_episodes=N --eval_env.randomize_hand_positions=true) instead of the papers' one
# deterministic episode; such runs go to <method>_eval<N>__<song>.
# EVAL_OFFSETS=N (N > 0, over EVAL_EPISODES) scores each point as the mean over N fixed hand offsets evenly over
# +-5 cm (--eval_offsets=N: the same starts for every run and checkpoint, the grid of experiments/residual_offsets);
# such runs go to <method>_grid<N>__<song>.
# SEED=N (N != 0) runs with --seed N (the networks, the warm-up and every training reset; the evaluations' random
# offsets come from reset seeds 1000003+N .. 1000003+N+EVAL_EPISODES-1, so two seeds' curves are scored on different
# starts: compare seeds on the fixed grid); such runs go to <name>_seed<N>__<song>.
# Every run is resumable: rerun this script to continue (each call gets a fresh --max-wall-time budget), or raise
# STEPS (a run resumes only with the config it started with). Run from the repository root:
#   STEPS=50000 WALL=3500 SONGS="robopianist/CMajorScaleTwoHands seg-a9a46f03a363" experiments/specialist_curves/run.sh
#   .venv/bin/python experiments/specialist_curves/specialist_curves.py runs/curves --png runs/curves/curves.png
#   .venv/bin/python experiments/specialist_curves/specialist_curves.py runs/curves --at 0 50000 200000 --table-only --markdown
#   .venv/bin/python experiments/residual_offsets/residual_offsets.py runs/curves/residual_lift_eval5__* --markdown
# METHODS picks the columns, e.g. the residual alone, one core per song:
#   METHODS=residual STEPS=50000 SONGS="robopianist/TwinkleTwinkleRousseau seg-b1af9512e2ff" experiments/specialist_curves/run.sh
set -euo pipefail
STEPS=${STEPS:-50000}
WALL=${WALL:-3500}
SONGS=${SONGS:-"robopianist/CMajorScaleTwoHands seg-a9a46f03a363"}   # seg-a9a46f03a363: bwv190.7, an in-split segment outside train-12
OUT=${OUT:-runs/curves}
METHODS=${METHODS:-"plain residual"}
EVAL_EPISODES=${EVAL_EPISODES:-1}
EVAL_OFFSETS=${EVAL_OFFSETS:-0}
SEED=${SEED:-0}
export OMP_NUM_THREADS=1 MUJOCO_GL=egl HF_HUB_OFFLINE=1 WANDB_MODE=disabled
mkdir -p "$OUT"
for song in $SONGS; do
  for method in $METHODS; do
    case $method in
      residual) flags=() ;;
      residual003) flags=(--residual.scale=0.03) ;;
      residual_lift) flags=(--residual.prior_options.lift_wrong=true) ;;
      residual_lift_narrow) flags=(--residual.prior_options.lift_wrong=true --residual.warmup=prior --droq.log_std_max=-1.6) ;;
      residual_lift_penalty) flags=(--residual.prior_options.lift_wrong=true --residual.penalty=0.5) ;;
      residual_lift_nocollision) flags=(--residual.prior_options.lift_wrong=true --env.collision_weight=0) ;;
      residual_lift_rand) flags=(--residual.prior_options.lift_wrong=true --env.randomize_hand_positions=true) ;;
      residual_lift_utd1) flags=(--residual.prior_options.lift_wrong=true --droq.update_interval=1) ;;
      residual_lift_utd025) flags=(--residual.prior_options.lift_wrong=true --droq.update_interval=4) ;;
      residual_lift_tau05) flags=(--residual.prior_options.lift_wrong=true --droq.tau=0.05) ;;
      residual_lift_actor1e4) flags=(--residual.prior_options.lift_wrong=true --droq.actor_lr=1e-4) ;;
      residual_lift_avg) flags=(--residual.prior_options.lift_wrong=true --droq.policy_average_rate=0.001) ;;
      plain) flags=(--residual=null --droq.replay_size=50000) ;;
      *) echo "unknown method $method (residual, residual003, residual_lift, residual_lift_narrow, residual_lift_penalty, residual_lift_nocollision, residual_lift_rand, residual_lift_utd1, residual_lift_utd025, residual_lift_tau05, residual_lift_actor1e4, residual_lift_avg, plain)" >&2; exit 2 ;;
    esac
    name=$method
    if [ "$EVAL_OFFSETS" -gt 0 ]; then
      flags+=(--eval_offsets="$EVAL_OFFSETS")
      name=${method}_grid$EVAL_OFFSETS
    elif [ "$EVAL_EPISODES" -gt 1 ]; then
      flags+=(--eval_episodes="$EVAL_EPISODES" --eval_env.randomize_hand_positions=true)
      name=${method}_eval$EVAL_EPISODES
    fi
    if [ "$SEED" -ne 0 ]; then
      flags+=(--seed "$SEED")
      name=${name}_seed$SEED
    fi
    dir="$OUT/${name}__${song//\//_}"
    resume=()
    [ -f "$dir/checkpoints/LATEST" ] && resume=(--resume)
    nice -n 5 .venv/bin/pianoverse specialist train --song "$song" --recipe recipes/specialist_residual_droq_cpu.yaml \
      --steps "$STEPS" --max-wall-time "$WALL" --out "$dir" "${resume[@]}" "${flags[@]}" > "$dir.log" 2>&1 &
  done
  wait   # plain and residual of one song run side by side under the same load
done
