# The eight sphere specialists (scales 0.3 ... 1.0) in one simulation: 8 strided partitions of 4096 worlds,
# one goal curriculum per teacher (curriculum.per_object, set by --teachers), budgeted in env steps.
#   tacbpm-train --preset teachers_spheres --device cuda:0
# The single-teacher recipe (cfg/teacher_sphere.yaml: 95.3 % on sphere_0.5 after 45.9 M env steps) for each.
# Budget: 500 iterations (262 M env steps, 32.8 M per teacher), about 30 min on an H100 at the 138-152 k
# env-steps/s its first 30 iterations ran at (commit d0ef2e2); not yet run to the end or evaluated.
task: InHandAnyPose
teachers: spheres
env:
  scene: {num_envs: 32768}
  sim: {njmax: 256}
agent:
  num_steps_per_env: 16
  num_mini_batches: 4
  num_learning_epochs: 5
  learning_rate: 5.0e-4
  schedule: adaptive
  desired_kl: 0.016
  reward_scale: 0.01
  max_iterations: 3000
  max_env_steps: 262144000
  save_interval: 50
