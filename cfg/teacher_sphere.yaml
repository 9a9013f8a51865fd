# One sphere specialist (PPO teacher) at the paper's scale: 8192 worlds on one GPU.
#   tacbpm-train --preset teacher_sphere --object sphere_0.5 --device cuda:0
task: InHandAnyPose
object: sphere_0.5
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
