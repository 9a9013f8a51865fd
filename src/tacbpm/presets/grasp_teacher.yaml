# Grasp-to-AnyPose teacher (PPO with privileged object state): the rubber-hammer family with continuous
# scale randomization 0.9 … 1.1, 8192 worlds on one GPU.
#   tacbpm-train --preset grasp_teacher --device cuda:0
task: GraspAnyPose
object: rubber_hammer
env:
  scene: {num_envs: 8192}
  randomization:
    object_scale: [0.9, 1.1]
agent:
  num_steps_per_env: 16
  num_mini_batches: 4
  num_learning_epochs: 5
  learning_rate: 5.0e-4
  schedule: adaptive
  desired_kl: 0.016
  max_iterations: 5000
  save_interval: 50
