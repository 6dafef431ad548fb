# The shipped comparison (about an hour on 2 cores; raise n1, tasks, epochs and
# eval_trials for a stronger result at a few hours):
# w/o SRP: N1 full-stage per task; w/ SRP: + N2 = 2 N1 SRP-only (p_srp = 66%, PIP repeated
# floor(N2/N1) = 2 times); upper bound: 3 N1 full-stage. Zero-shot scenes, the whole task from
# the scene's random arm pose, scored 1 / 0.5 / 0 as in the paper; state + detection policy,
# the same number of optimiser steps in every arm.
name: srp_comparison
tasks: [yellow_can, green_cylinder]
n1: 5
srp_ratio: 2
upper_ratio: 3
arms: [wo_srp, w_srp, upper]
train_steps: 6000
eval_trials: 8
eval_split: zeroshot
eval_init: random
max_trial_s: 20.0
workers: 2
seed: 0
