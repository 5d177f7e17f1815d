#!/usr/bin/env bash
# Learning curves of plain vs residual DroQ (GitHub issue 11 §3) on one CPU core per run, two runs at a time.
# Every method is recipes/specialist_residual_droq_cpu.yaml with field flags (`specialist train ... --key=value`):
#   residual     the recipe as it is: the IK prior, residual scale 0.1
#   residual003  --residual.scale=0.03: PianoMime's residual scale (docs/references.md §8)
#   residual_lift --residual.prior_options.lift_wrong=true: the prior with IKConfig.lift_wrong (a free finger on a
#                key the goal holds up is lifted; docs/references.md §7). The main method: its 12 songs at
#                STEPS=200000 (EVAL_EPISODES=5) are docs/references.md §8's table, printed from the runs by
#                benchmarks/specialist_curves.py --methods residual_lift_eval5 --grid 11 (after
#                benchmarks/residual_offsets.py); the figures live there, not here. Seeds: SEED=1, SEED=2 (§8)
#   residual_lift_narrow  residual_lift plus --residual.warmup=prior --droq.log_std_max=-1.6: the residual's
#                exploration std stays at most 0.2 (before the tanh), so the mean action that is evaluated is
#                what was explored (docs/references.md §8). Measured (stop 34, 5 offsets, 50k; median from 25k):
#                seg-66a8e272c393 0.698 -> 0.640 (0.640), seg-2958ea084375 0.651 -> 0.593 (0.636); on the 11-offset grid
#                (benchmarks/residual_offsets.py) +0.012 and -0.032 against the prior
#   residual_lift_penalty  residual_lift plus --residual.penalty=0.5: each reward loses 0.5 x the mean square of
#                the residual (in units of its bound), so the residual stays near the prior unless a correction pays
#   residual_lift_nocollision  residual_lift plus --env.collision_weight=0: a diagnostic, not RP1M's reward. The
#                hand-hand contact term is where a residual's return grows (seg-1cf87505ceb3 at 112k: +118 of +115,
#                F1 unchanged), so this run asks what the residual learns when the return is keys only. Measured
#                (stop 27 on, 5 offsets, F1 at 50k and the median from 25k, against residual_lift side by side):
#                seg-b8b1b8a7cf3f 0.753/0.694 vs 0.757/0.693, seg-b1af9512e2ff 0.824/0.877 vs 0.895/0.895,
#                seg-e434cd38c2a0 0.599/0.619 vs 0.556/0.550, seg-027d184bd438 0.681/0.681 vs 0.608/0.640
#   residual_lift_f1  residual_lift plus --env.key_reward=step_f1: a diagnostic, not RP1M's reward. robopianist's key
#                term loses half its value on one false press but a missed key of k only up to 0.5/k, and the residual
#                at 50k gave up recall for precision (docs/references.md §8); this run prices a miss like a false press.
#                Measured (4 songs that lost ~0.1, 5 offsets, 50k): median F1 0.582 at 50k (0.620 from 25k) against
#                residual_lift's 0.550 (0.587) and the priors' 0.652: higher on 3 of 4, every run below its prior
#   residual_lift_keys  residual_lift plus --env.key_reward=f1 --env.ot_weight=0 --env.collision_weight=0: a keys-only
#                reward, not RP1M's: each step pays its key F1 (+ sustain + energy) and nothing for fingertips near
#                keys, key travel short of a press or contact-free forearms, shaping a learner on a prior that already
#                reaches the keys does not need. Measured (stop 34, 5 offsets, 50k; median from 25k): seg-66a8e272c393
#                0.698 -> 0.695 (0.630), seg-2958ea084375 0.651 -> 0.605 (0.580); on the 11-offset grid +0.081 (above
#                the prior on 11 of 11) and -0.011 (docs/references.md §8)
#   residual_lift_rand  residual_lift plus --env.randomize_hand_positions=true: train from robopianist's random hand
#                offsets, the starts that EVAL_EPISODES>1 evaluates on (the recipe trains from the one fixed start).
#                Measured (as residual_lift_f1): 0.526 at 50k (0.577 from 25k) against residual_lift's 0.550 (0.587)
#                Stop 34, the 11-offset grid at 50k: seg-66a8e272c393 -0.092, seg-2958ea084375 -0.081 against the prior
#                (-0.070 and -0.187 at offsets >= 4 cm): training from random starts did not remove the far losses
#   residual_lift_utd1  residual_lift plus --droq.update_interval=1: one update per env step (RoboPianist's UTD 1)
#                instead of RP1M's one per 2 steps; twice the updates. Measured (stop 28, seg-b8b1b8a7cf3f, 5 offsets):
#                F1 at 50k 0.680 against residual_lift's 0.757, median of the evaluations from 25k 0.618 against 0.693
#   residual_lift_utd025  residual_lift plus --droq.update_interval=4: one update per 4 env steps (half the updates)
#   residual_lift_tau05   residual_lift plus --droq.tau=0.05: the target rate RP1M's Table 4 prints ("EMA 0.05"),
#                not RoboPianist's 0.005 (the default, docs/references.md §11). Measured (stop 28, as utd1): 0.745 at 50k,
#                median from 25k 0.664, against 0.757 and 0.693
#   residual_lift_actor1e4  residual_lift plus --droq.actor_lr=1e-4: a third of the actor's step size. Why: the
#                residual's evaluations swing by +-0.1 F1 between points 2.5k steps apart (seg-b8b1b8a7cf3f, 5 offsets
#                each), so the policy moves more between evaluations than it gains. Measured (stop 29, as utd1): 0.694 at
#                50k, median from 25k 0.645 and SD 0.100 of those evaluations, against 0.757, 0.693 and 0.049
#   residual_lift_avg  residual_lift plus --droq.policy_average_rate=0.001: evaluate (and save) a polyak average of
#                the actor over about 1000 updates (2k env steps) instead of the online actor; exploration unchanged.
#                Measured (stop 29, as utd1): 0.731 at 50k, median from 25k 0.713, SD 0.039 (within one run's noise)
#   plain        --residual=null --droq.replay_size=50000: RP1M's DroQ with the same CPU budget (the 50k runs of the
#                table used a 50k replay; a replay never evicts before it is full, so at 50k steps it acts as 200k)
# EVAL_EPISODES=N (N > 1) evaluates each point as the mean of N episodes with robopianist's
# randomize_hand_positions (--eval_episodes=N --eval_env.randomize_hand_positions=true) instead of the papers' one
# deterministic episode, which is one sample of a chaotic simulation (benchmarks/eval_noise.py: F1 SD 0.02-0.07 per
# song); such runs go to <method>_eval<N>__<song>.
# EVAL_OFFSETS=N (N > 0, over EVAL_EPISODES) scores each point as the mean over N fixed hand offsets evenly over
# +-5 cm (--eval_offsets=N: the same starts for every run and checkpoint, benchmarks/residual_offsets.py's grid);
# such runs go to <method>_grid<N>__<song>.
# SEED=N (N != 0) runs with --seed N (the networks, the warm-up and every training reset; the evaluations' random
# offsets come from reset seeds 1000003+N .. 1000003+N+EVAL_EPISODES-1, so two seeds' curves are scored on different
# starts: compare seeds on the fixed grid of benchmarks/residual_offsets.py); such runs go to <name>_seed<N>__<song>.
# Every run is resumable: rerun this script to continue (each call gets a fresh --max-wall-time budget), or raise
# STEPS (a run resumes only with the config it started with).
#   STEPS=50000 WALL=3500 SONGS="robopianist/CMajorScaleTwoHands seg-a9a46f03a363" recipes/specialist_residual_curves.sh
#   .venv/bin/python benchmarks/specialist_curves.py runs/curves --png runs/curves/curves.png
#   .venv/bin/python benchmarks/specialist_curves.py runs/curves --at 0 50000 200000 --table-only --markdown   # the table
#   .venv/bin/python benchmarks/residual_offsets.py runs/curves/residual_lift_eval5__* --markdown   # each run's model
#     against its prior from 11 fixed hand offsets (-5..5 cm), one deterministic episode each: a paired comparison
# METHODS picks the columns, e.g. the residual alone (stop 21's 50k figures, one core per song):
#   METHODS=residual STEPS=50000 SONGS="robopianist/TwinkleTwinkleRousseau seg-b1af9512e2ff" recipes/specialist_residual_curves.sh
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
      residual_lift_f1) flags=(--residual.prior_options.lift_wrong=true --env.key_reward=step_f1) ;;
      residual_lift_keys) flags=(--residual.prior_options.lift_wrong=true --env.key_reward=f1 --env.ot_weight=0 --env.collision_weight=0) ;;
      residual_lift_rand) flags=(--residual.prior_options.lift_wrong=true --env.randomize_hand_positions=true) ;;
      residual_lift_utd1) flags=(--residual.prior_options.lift_wrong=true --droq.update_interval=1) ;;
      residual_lift_utd025) flags=(--residual.prior_options.lift_wrong=true --droq.update_interval=4) ;;
      residual_lift_tau05) flags=(--residual.prior_options.lift_wrong=true --droq.tau=0.05) ;;
      residual_lift_actor1e4) flags=(--residual.prior_options.lift_wrong=true --droq.actor_lr=1e-4) ;;
      residual_lift_avg) flags=(--residual.prior_options.lift_wrong=true --droq.policy_average_rate=0.001) ;;
      plain) flags=(--residual=null --droq.replay_size=50000) ;;
      *) echo "unknown method $method (residual, residual003, residual_lift, residual_lift_narrow, residual_lift_penalty, residual_lift_nocollision, residual_lift_f1, residual_lift_keys, residual_lift_rand, residual_lift_utd1, residual_lift_utd025, residual_lift_tau05, residual_lift_actor1e4, residual_lift_avg, plain)" >&2; exit 2 ;;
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
