# The smallest end-to-end run (CI): one task, N1 = 1, w/o and w/ SRP (N2 = 2).
name: ci
tasks: [yellow_can]
n1: 1
arms: [wo_srp, w_srp]
train_steps: 200
eval_trials: 2
eval_split: zeroshot
eval_init: near
max_trial_s: 6.0
workers: 2
seed: 0
