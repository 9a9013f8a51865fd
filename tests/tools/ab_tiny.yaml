# A CPU-sized A/B file for tests/tools/test_campaign.py (cfg/ab/teachers.yaml's layout).
preset: teacher_sphere
object: sphere_0.5
env_steps: 256
eval_episodes: 4
eval_envs: 4
variants:
  substeps6: {env: {sim: {substeps: 6}, scene: {num_envs: 8}}}
