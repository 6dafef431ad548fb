# The part of configs/experiment.yaml that fits a 2-core afternoon (about 90 minutes): the
# sweep at N1 = 5 and 10 (w/o and w/ SRP), the novel target, one training seed, 100 zero-shot
# trials per arm (paired scene seeds).
name: srp_study_small
tasks: [yellow_can, green_cylinder, grey_puck]
n1: [5, 10]
arms: [wo_srp, w_srp]
srp_ratio: 2
novel: red_cylinder
train_seeds: [0]
train_steps: 6000
eval_trials: 100
eval_split: zeroshot
eval_init: random
srp_split: zeroshot
max_trial_s: 20.0
workers: 2
seed: 0
