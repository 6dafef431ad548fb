arms:
- wo_srp
- w_srp
bags: false
batch_size: 64
epochs: 10
eval_init: random
eval_split: zeroshot
eval_trials: 20
grasps: top_down
lr: 0.001
max_trial_s: 20.0
mixture_p:
- 0.0
- 0.33
- 0.5
- 0.67
- 0.8
- 0.9
mixture_total: 0
n1:
- 3
name: demo_srp
novel: ''
novel_n2: 0
point_trials: 0
policy: state
reference_split: null
reference_trials: 0
seed: 0
shift_m: 0.12
srp_ratio: 2
srp_split: zeroshot
srp_tail_min: 0
tasks:
- yellow_can
- green_cylinder
train_seeds:
- 0
train_steps: 3000
upper_n1: []
upper_ratio: 3
val_fraction: 0.0
workers: 2
yaw_deg: 180.0
