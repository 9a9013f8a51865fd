# Axis-Conditioned Rotation downstream training (the paper's downstream PPO settings, downstream_paper) with
# the paper's randomization: object (scale), contact (friction), mass, actuation (servo gains), observation
# noise (joints, tactile), pushes and gravity.
#   tacbpm-train --preset axis_rotation --object block_03 --prior runs/.../prior.pt --device cuda:0
base: downstream_paper
task: AxisRotation
env:
  randomization:
    object_scale: [0.9, 1.1]
    object_mass: [0.8, 1.2]
    object_friction: [0.7, 1.3]
    actuator_gain: [0.85, 1.15]
    gravity_magnitude: [9.3, 10.3]
    gravity_tilt: 0.1
    push_probability: 0.02
    push_velocity: 0.1
  observation: {joint_noise: 0.01}
  tactile: {force_noise_rel: 0.05, position_noise: 0.001, dropout: 0.01, gain_range: [0.9, 1.1]}
