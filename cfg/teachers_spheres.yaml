# The eight sphere specialists (scales 0.3 ... 1.0) in one simulation: 8 strided partitions of 1024 worlds.
#   tacbpm-train --preset teachers_spheres --device cuda:0
task: InHandAnyPose
teachers: spheres
env:
  scene: {num_envs: 8192}
agent:
  num_steps_per_env: 16
  num_mini_batches: 4
  num_learning_epochs: 5
  learning_rate: 5.0e-4
  schedule: adaptive
  desired_kl: 0.016
  max_iterations: 3000
  save_interval: 50
