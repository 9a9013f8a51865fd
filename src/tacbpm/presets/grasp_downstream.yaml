# Grasp-to-AnyPose downstream PPO (TacBPM residual latent on the arm-hand prior, and the raw-action
# baseline with the same settings): 8192 worlds, the paper's downstream PPO settings, success moves on to
# the next goal, and no object angular-velocity penalty.
#   tacbpm-train --preset grasp_downstream --object small_hammer --prior runs/GraspAnyPose/<distill>/prior.pt --device cuda:0
#   tacbpm-train --preset grasp_downstream --object small_hammer --variant scratch --device cuda:0
task: GraspAnyPose
env:
  scene: {num_envs: 8192}
  reward: {object_ang_vel_l2: 0.0}
agent:
  num_steps_per_env: 8
  learning_rate: 3.0e-4
  schedule: fixed
  mini_batch_size: 32768
  num_learning_epochs: 5
  max_iterations: 3000
  save_interval: 50
