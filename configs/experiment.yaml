# The shipped comparison: a few hours on 2 cores.
# w/o SRP: N1 full-stage per task; w/ SRP: + N2 = 2 N1 SRP-only (p_srp = 66%);
# upper bound: 3 N1 full-stage. Zero-shot evaluation with the arm starting near the target.
name: srp_comparison
tasks: [yellow_can, red_cube, green_cylinder, purple_bar]
n1: 10
srp_ratio: 2
upper_ratio: 3
arms: [wo_srp, w_srp, upper]
epochs: 12
batch_size: 64
eval_trials: 40
eval_split: zeroshot
eval_init: near
max_trial_s: 20.0
workers: 2
seed: 0
