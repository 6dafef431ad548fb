# `make demo`: about 15 minutes on 2 cores (tests/runs/test_demo_config.py keeps it small).
# One full-stage and one SRP-only collection per task, shared by the seen-object policy (every
# full-stage demo, evaluated on the test split) and the SRP comparison (the small version of
# configs/experiment.yaml, evaluated zero-shot).
tasks: [yellow_can, green_cylinder]
full_episodes: 10
train_steps: 3000
train_threads: 1
seen_split: test
seen_trials: 40
srp_n1: 3
srp_ratio: 2
srp_trials: 20
srp_split: zeroshot
eval_init: random
max_trial_s: 20.0
export_fps: 10
workers: 2
seed: 0
study: bags/results/srp_study
