# One sphere specialist (PPO teacher) at the paper's scale: 8192 worlds on one GPU, budgeted in env steps.
#   tacbpm-train --preset teacher_sphere --object sphere_0.5 --device cuda:0
# Goals continue past success in training (the task default), one curriculum decides per attempt, and the
# learner sees rewards x 0.01 (value targets ~1 instead of ~100 under rsl_rl's value clip of 0.2).
# njmax 256: MuJoCo-Warp's constraint rows per world (Newton sizes 1320; the busiest world of a sphere_1.0 hand
# under random targets used 114); a world that needs more is counted in the log (Physics/constraint_overflow).
# The budget is where the A/B rows were measured (350 iterations); what it reaches: results/ab/teachers.md and
# the zoo's teacher_sphere_0.5 (zoo/manifest.yaml).
task: InHandAnyPose
object: sphere_0.5
env:
  scene: {num_envs: 8192}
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
  max_env_steps: 45875200
  save_interval: 50
