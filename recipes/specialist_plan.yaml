# The plan expert (pianoverse.control.plan): a specialist computed for its song, no training. The whole-song
# fingering and hand paths, the slides commanded ahead of their lag, then learning control on the simulator.
#   pianoverse specialist plan --song <ID> --out runs/plan/<ID> --recipe recipes/specialist_plan.yaml
#   pianoverse eval --policy runs/plan/<ID> --songs <ID> --out runs/eval_plan_<ID>
# Every field is a PlanConfig field (the values here are the defaults); --iterations / --plan-options override.
# Measured: docs/results/plan_expert.md.
iterations: 3          # learning iterations after the plan as computed (iteration 0); the best one is saved
slide_pin: 30.0        # the tracker's QP: pull of the tx slide to the planned position
residual_gain: 4.0     # the QP's own slide change added to the slide command, times this
wrist_cost: 0.0        # posture weight of WRJ2 and the fingers' abduction in the QP (0: the IK's)
feedback: 0.5          # share of the slides' two-step state correction applied each step
lateral_gain: 1.0      # learning control: share of a note's lateral error its targets move by
depth_step: 0.002      # m deeper a pressed-short note is sent
slide_gain: 1.0        # share of a hand's mean lateral error its slide command moves by
feedforward: true      # command the slides with their plant's feed-forward (false: the study's ablation)
