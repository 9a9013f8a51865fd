# The paper's downstream PPO settings, shared by TacBPM and every baseline: 8192 worlds, horizon 8,
# Adam 3e-4 with a fixed schedule, minibatches of 32768 samples, five epochs.
#   tacbpm-train --preset downstream_paper --object block_03 --prior runs/.../prior.pt --device cuda:0
#   tacbpm-train --preset downstream_paper --object block_03 --variant scratch --device cuda:0
task: InHandAnyPose
env:
  scene: {num_envs: 8192}
agent:
  num_steps_per_env: 8
  learning_rate: 3.0e-4
  schedule: fixed
  mini_batch_size: 32768
  num_learning_epochs: 5
  max_iterations: 3000
  save_interval: 50
