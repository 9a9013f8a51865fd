task: InHandAnyPose
seed: 0
name: teachers-03-07
command: train.py --preset teachers_spheres --teachers sphere_0.3,sphere_0.7 --env.scene.num-envs
  8192 --env.sim.substeps 6 --agent.max-env-steps 52428800 --agent.max-wall-time 422
  --run-dir /tmp/campaign/teachers-03-07/runs/2026-12-21_22-20-29_teachers-03-07 --name
  teachers-03-07 --device cuda:0 --seed 0 --no-progress
teachers:
- sphere_0.3
- sphere_0.7
variant: null
prior: null
pretrained: null
env:
  task: InHandAnyPose
  scene:
    num_envs: 8192
    objects:
    - sphere_0.3
    - sphere_0.7
    robot: null
    device: cuda:0
    seed: 0
    table:
      enabled: false
      center:
      - 0.6
      - 0.0
      half_size:
      - 0.35
      - 0.5
      height: 0.4
      thickness: 0.04
      friction: 0.8
  sim:
    control_dt: 0.05
    substeps: 6
    solver_iterations: 20
    ls_iterations: 20
    impratio: 10.0
    contact_gap: 0.005
    use_graph: true
    ground_plane: true
    tolerance: null
    ls_tolerance: null
    njmax: 256
    nconmax: null
  tactile:
    smoothing: 0.5
    threshold: 0.1
    force_noise: 0.0
    force_noise_rel: 0.0
    position_noise: 0.0
    dropout: 0.0
    gain_range:
    - 1.0
    - 1.0
    taxels: null
  action:
    ema: 0.6
    relative_joints: []
    relative_step: 0.05
  observation:
    history: 3
    joint_noise: 0.0
  reward:
    object_rot_dist_inv: 0.5
    object_rot_progress: 20.0
    goal_reached: 50.0
    object_pos_drift: -10.0
    action_l2: -0.005
    action_rate_l2: -0.02
    posture_l2: -0.005
    torque_l2: -0.05
    work: -0.05
    object_drop: -50.0
  termination:
    success_tolerance: 0.2
    continue_after_success: true
    goal_timeout: 100
    drop_height: 0.03
    max_distance: 0.15
    episode_length: 400
  curriculum:
    enabled: true
    start_angle: 0.8
    max_angle: 3.141592653589793
    angle_step: 0.2
    start_tolerance: 0.4
    success_rate: 0.6
    retreat_rate: 0.0
    window: 200
    attempts_per_world: 1.0
    per_object: true
  randomization:
    object_scale:
    - 1.0
    - 1.0
    object_mass:
    - 1.0
    - 1.0
    object_friction:
    - 1.0
    - 1.0
    actuator_gain:
    - 1.0
    - 1.0
    gravity_magnitude:
    - 9.81
    - 9.81
    gravity_tilt: 0.0
    push_probability: 0.0
    push_velocity: 0.0
    reset_joint_noise: 0.02
    reset_object_noise: 0.001
    obs_delay:
    - 0
    - 0
    tactile_delay:
    - 0
    - 0
    taxel_delay:
    - 0
    - 0
    action_delay:
    - 0
    - 0
  command:
    switch_every: 0.0
    fixed_command: -1
  grasp:
    keypoint_offset: 0.05
    goal_tolerance: 0.05
    goal_low:
    - -0.15
    - -0.2
    - 0.12
    goal_high:
    - 0.05
    - 0.2
    - 0.35
    goal_step: 0.15
    goal_max_angle: 3.141592653589793
    place_low:
    - -0.12
    - -0.12
    place_high:
    - 0.05
    - 0.12
    lift_height: 0.1
    error_cap_cm: 20.0
    error_cap_deg: 20.0
  calibration: null
  use_grasp_cache: true
agent:
  num_steps_per_env: 16
  max_iterations: 3000
  max_env_steps: 52428800
  save_interval: 50
  max_wall_time: 422.0
  learning_rate: 0.0005
  schedule: adaptive
  desired_kl: 0.016
  num_learning_epochs: 5
  num_mini_batches: 4
  mini_batch_size: 0
  clip_param: 0.2
  gamma: 0.99
  lam: 0.95
  value_loss_coef: 1.0
  entropy_coef: 0.002
  max_grad_norm: 1.0
  reward_scale: 0.01
  clipped_value_loss: true
  actor_hidden_dims:
  - 512
  - 256
  - 128
  critic_hidden_dims:
  - 512
  - 256
  - 128
  activation: elu
  init_std: 0.2
  torch_compile_mode: null
  actor_class: target_residual
  latent_init_std_ratio: 0.5
  latent_action_std: 0.05
  actor_obs:
  - student
  - goal
  - privileged
  critic_obs:
  - critic
