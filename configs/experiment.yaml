# The shipped SRP study (issue 11), sized for one to two hours on 2 cores:
# - N1 sweep at 2 and 5 full-stage episodes per task (the limited-PIP regime; at 5 the w/o
#   SRP policy already places 63 of 100): w/o SRP, w/ SRP (+ N2 = 2 N1 SRP-only, p_srp = 0.67,
#   PIP repeated floor(N2/N1) = 2 times); the upper bound (3 N1 full-stage) at 5;
# - the mixture curve at N1 + N2 = 15 per task, p_srp 0 .. 0.8, with SR = k ln(1 - p) + b
#   fitted (p_srp = 0 is the N1 = 5 upper bound's run, 0.67 the N1 = 5 w/ SRP run);
# - a novel target (red_cylinder) with 10 SRP-only episodes, trained beside the three tasks
#   at N1 = 2;
# - 3 training seeds; the headline pair (N1 = 2, the limited-PIP regime, where w/o SRP is
#   below 50%) gets 67 zero-shot trials per seed (201 distinct scenes, paired across arms),
#   every other arm 20 (60); whole task from a random arm pose, state + detection policy,
#   6000 optimiser steps each, every arm on all its episodes (no validation hold-out), the
#   pre-grasp augmentation turning samples about the target (yaw_deg 180).
# Full-stage data: train-split scenes; SRP-only: zero-shot-distribution scenes (seeds never
# meet the evaluation's).
name: srp_study
tasks: [yellow_can, green_cylinder, grey_puck]
n1: [2, 5]
arms: [wo_srp, w_srp, upper]
upper_n1: [5]
srp_ratio: 2
upper_ratio: 3
mixture_total: 15
mixture_p: [0.0, 0.33, 0.67, 0.8]
novel: red_cylinder
novel_n2: 10
train_seeds: [0, 1, 2]
train_steps: 6000
val_fraction: 0.0
yaw_deg: 180.0
eval_trials: 67
point_trials: 20
eval_split: zeroshot
eval_init: random
srp_split: zeroshot
max_trial_s: 20.0
workers: 2
seed: 0
