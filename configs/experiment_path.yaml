# w/ SRP at N1 = 5 with SRP-only paths shaped like the full-stage approach (stand-off, then
# straight in); the w/o SRP arm is study_small's (same full-stage data, same scenes).
name: srp_study_path
tasks: [yellow_can, green_cylinder, grey_puck]
n1: [5]
arms: [wo_srp, w_srp]
srp_ratio: 2
train_seeds: [0]
train_steps: 6000
eval_trials: 100
eval_split: zeroshot
eval_init: random
srp_split: zeroshot
max_trial_s: 20.0
workers: 2
seed: 0
