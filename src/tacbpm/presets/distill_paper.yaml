# The paper's distillation settings: 8192 worlds (1024 per sphere teacher), horizon 8, Adam 3e-4,
# minibatches of 32768 samples, five epochs.
#   tacbpm-distill --preset distill_paper --teachers runs/InHandAnyPose/<teachers-run> --device cuda:0
env:
  scene: {num_envs: 8192}
distill:
  num_steps_per_env: 8
  learning_rate: 3.0e-4
  mini_batch_size: 32768
  num_learning_epochs: 5
  max_iterations: 1500
  save_interval: 50
