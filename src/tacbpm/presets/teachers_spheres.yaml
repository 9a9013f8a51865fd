# The eight sphere specialists (scales 0.3 ... 1.0) in one simulation: 8 strided partitions of 4096 worlds,
# one goal curriculum per teacher (curriculum.per_object, set by --teachers), each with the single-teacher
# recipe (teacher_sphere), budgeted in env steps: 500 iterations (262 M env steps, 32.8 M per teacher).
#   tacbpm-train --preset teachers_spheres --device cuda:0
base: teacher_sphere
object: null
teachers: spheres
env:
  scene: {num_envs: 32768}
agent:
  max_env_steps: 262144000
