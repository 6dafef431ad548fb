# The shipped SRP study (issue 11's design; about 10 hours of evaluation on 2 cores at
# ~17 trials/min, so run it on a bigger machine or a Ray cluster, or cut eval_trials):
# - N1 sweep: w/o SRP (N1 full-stage per task), w/ SRP (+ N2 = 2 N1 SRP-only, p_srp = 0.67,
#   PIP repeated floor(N2/N1) = 2 times), upper bound (3 N1 full-stage), at N1 = 5, 10, 20;
# - the mixture curve at N1 + N2 = 15 per task, p_srp 0 .. 0.8, with SR = k ln(1 - p) + b fitted;
# - a novel target (red_cylinder) with SRP-only data, trained beside the three tasks;
# - 3 training seeds, 200 zero-shot trials each, the same scene seeds in every arm (paired),
#   whole task from a random arm pose, state + detection policy, 6000 optimiser steps each.
# Full-stage data: train-split scenes; SRP-only: zero-shot-distribution scenes (seeds never
# meet the evaluation's).
name: srp_study
tasks: [yellow_can, green_cylinder, grey_puck]
n1: [5, 10, 20]
arms: [wo_srp, w_srp, upper]
srp_ratio: 2
upper_ratio: 3
mixture_total: 15
mixture_p: [0.0, 0.33, 0.67, 0.8]
novel: red_cylinder
train_seeds: [0, 1, 2]
train_steps: 6000
eval_trials: 200
eval_split: zeroshot
eval_init: random
srp_split: zeroshot
max_trial_s: 20.0
workers: 2
seed: 0
