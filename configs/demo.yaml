# `make demo`: about 15 minutes on 2 cores. Collect full-stage and SRP-only episodes of two
# tasks, mix without and with SRP data, train both, evaluate both zero-shot.
name: demo
tasks: [yellow_can, grey_puck]
n1: 3
srp_ratio: 2
arms: [wo_srp, w_srp]
train_steps: 3000
eval_trials: 4
eval_split: zeroshot
eval_init: random
max_trial_s: 20.0
workers: 2
seed: 0
