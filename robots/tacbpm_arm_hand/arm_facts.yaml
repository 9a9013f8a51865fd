# Facts table for the 7-DoF arm of the arm-hand embodiment, the only input (with the hand's
# hand.xml) of tools/make_arm_hand.py, which writes arm_hand.xml next to this file. Edit here, then run
#   python tools/make_arm_hand.py
# and commit both files; tests check that the generator reproduces arm_hand.xml byte for byte.
#
# Kinematics: the Franka Emika Panda's published modified (Craig) Denavit-Hartenberg parameters
# (Franka Control Interface documentation, "Robot and interface specifications"): joint i's frame is
# Trans_x(a) Rot_x(alpha) Trans_z(d) Rot_z(q_i) from frame i-1, and the flange sits d_F = 0.107 m along
# joint 7's z. Joint limits and torque limits are the same document's; link masses are rounded from
# the published dynamic identification (Gaz et al., RA-L 2019). Links are capsules between joint
# origins (collision and inertia), so the arm is a kinematic and dynamic stand-in for the Panda, not
# its visual mesh. The paper's arm (a Sharpa North) is not public; any 7-DoF arm works the same way.
# Lengths in metres, angles in radians, torques in N·m, masses in kg.
name: tacbpm_arm_hand
link_radius: 0.055          # capsule radius of the arm links
link_rgba: "0.85 0.85 0.88 1"
base:
  radius: 0.08              # pedestal cylinder under joint 1 (collides with nothing it stands on)
  height: 0.06
joints:
  # [name, a, d, alpha [deg], lower, upper, torque, mass of the link it moves]
  # (the home posture is ARM_HOME_Q in src/tacbpm_tasks/assets/tacbpm_arm_hand_constants.py)
  - [arm_joint1, 0.0,     0.333,   0, -2.8973,  2.8973, 87.0, 4.97]
  - [arm_joint2, 0.0,     0.0,   -90, -1.7628,  1.7628, 87.0, 0.65]
  - [arm_joint3, 0.0,     0.316,  90, -2.8973,  2.8973, 87.0, 3.23]
  - [arm_joint4, 0.0825,  0.0,    90, -3.0718, -0.0698, 87.0, 3.59]
  - [arm_joint5, -0.0825, 0.384, -90, -2.8973,  2.8973, 12.0, 1.23]
  - [arm_joint6, 0.0,     0.0,    90, -0.0175,  3.7525, 12.0, 1.67]
  - [arm_joint7, 0.088,   0.0,    90, -2.8973,  2.8973, 12.0, 0.74]
flange_d: 0.107
servo:                      # position servos (stiff joint-impedance control of a torque-controlled arm)
  big:   {kp: 2000.0, kv: 200.0, armature: 0.1, damping: 1.0}     # joints 1-4
  small: {kp: 400.0,  kv: 40.0,  armature: 0.05, damping: 0.5}    # joints 5-7
hand_mount:
  # The hand's palm frame in the flange frame: the wrist (the palm's proximal edge) on the flange,
  # fingers along the flange's z (pointing away from the arm), palm normal along the flange's -x.
  adapter_length: 0.02      # wrist adapter cylinder between flange and palm edge
  adapter_radius: 0.035
  quat: [0.70710678, 0.0, -0.70710678, 0.0]   # (w, x, y, z): Rot_y(-90 deg)
# Bodies whose contact with the table is penalized (arm links and the palm; fingers may touch it).
table_contact_bodies: [arm_link3, arm_link4, arm_link5, arm_link6, arm_link7, palm]
