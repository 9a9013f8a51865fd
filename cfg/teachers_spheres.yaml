# The eight sphere specialists (scales 0.3 ... 1.0) in one simulation: 8 strided partitions of 4096 worlds,
# one goal curriculum per teacher (curriculum.per_object, set by --teachers), budgeted in env steps.
#   tacbpm-train --preset teachers_spheres --device cuda:0
# Not yet run on a GPU at these settings (see the teacher issue); the single-teacher recipe is cfg/teacher_sphere.yaml.
task: InHandAnyPose
teachers: spheres
env:
  scene: {num_envs: 32768}
agent:
  num_steps_per_env: 16
  num_mini_batches: 4
  num_learning_epochs: 5
  learning_rate: 5.0e-4
  schedule: adaptive
  desired_kl: 0.016
  reward_scale: 0.01
  max_iterations: 3000
  max_env_steps: 480000000
  save_interval: 50
