# Parameters of the sim node (nodes/sim_node.py). Override with `craft launch sim --params FILE`.
sim:
  ros__parameters:
    seed: 0
    split: train            # train | test | zeroshot
    objects: []             # scene pool; [] = every seen catalog object
    targets: []             # target candidates; [] = the pool
    physics_hz: 240
    joint_state_hz: 120     # must divide physics_hz
    camera_hz: 30           # must divide physics_hz
    cameras_enabled: true
    image_width: 128
    image_height: 128
    fov_deg: 60.0
    shadows: false
    real_time_factor: 0.0   # 0 = as fast as possible, 1 = real time
