# Facts table for the 22-DoF tactile hand (SharpaWave joint layout), the only input of
# tools/make_hand.py, which writes hand.xml (MJCF) next to this file. Edit here, then run
#   python tools/make_hand.py
# and commit both files; tests check that the generator reproduces hand.xml byte for byte.
#
# Frames: the palm faces +z (palm up), fingers point along +x, the thumb sits on -y (right hand).
# Every finger's local frame has x along the phalanx and z on the palmar (pad) side, so flexion
# is a rotation about local -y. Lengths in metres, angles in radians, torques in N·m.
name: tacbpm_hand
num_joints: 22
density: 1100.0            # [kg/m^3] plastic shell + servo, for every link
palm:
  half_size: [0.046, 0.044, 0.012]   # box, top face at z = 0
  mass: 0.35
link_radius: 0.0085        # capsule radius of every phalanx
pad_radius: 0.0093         # fingertip pad sphere (the tactile sensor), slightly proud of the phalanx
pad_friction: 1.0
link_friction: 0.8
servo:                     # position servo per joint class: gains, torque limit, reflected rotor inertia
  abd:  {kp: 3.0, kv: 0.12, torque: 0.8, armature: 0.004, damping: 0.02}
  flex: {kp: 4.0, kv: 0.15, torque: 1.2, armature: 0.004, damping: 0.02}
  pip:  {kp: 3.0, kv: 0.10, torque: 0.8, armature: 0.003, damping: 0.02}
  dip:  {kp: 2.0, kv: 0.08, torque: 0.5, armature: 0.002, damping: 0.02}
  cmc:  {kp: 5.0, kv: 0.20, torque: 2.0, armature: 0.006, damping: 0.03}
fingers:
  # base: position on the palm [m]; yaw/roll: base orientation Rz(yaw)·Rx(roll) [rad];
  # links: the three link lengths [m]; joints: three groups, group i sits at the start of link i
  # (two joints in a group share a point, joined by a small knuckle body), each joint
  # [name, axis (local), servo class, lower, upper, nominal].
  thumb:
    base: [-0.018, -0.040, -0.006]
    yaw: -0.70
    roll: -1.5708            # turns the thumb so its pad (local +z) faces the palm centre
    links: [0.065, 0.039, 0.0276]
    # links: metacarpal, proximal, distal; CMC (flex, abd), MCP (flex, abd), IP
    joints:
      - - [thumb_cmc_flex, [0, -1, 0], cmc,  -0.40, 1.20, 0.35]
        - [thumb_cmc_abd,  [0, 0, -1], cmc,   0.00, 1.40, 0.70]
      - - [thumb_mcp_flex, [0, -1, 0], flex, -0.30, 1.20, 0.30]
        - [thumb_mcp_abd,  [0, 0, 1],  abd,  -0.35, 0.35, 0.00]
      - - [thumb_ip,       [0, -1, 0], dip,  -0.30, 1.50, 0.30]
  index:
    base: [0.046, -0.0285, 0.0]
    yaw: 0.04
    links: [0.047, 0.0315, 0.026]
    joints:
      - - [index_mcp_abd,  [0, 0, 1],  abd,  -0.35, 0.35, 0.00]
        - [index_mcp_flex, [0, -1, 0], flex, -0.30, 1.60, 0.35]
      - - [index_pip,      [0, -1, 0], pip,   0.00, 1.75, 0.35]
      - - [index_dip,      [0, -1, 0], dip,   0.00, 1.40, 0.25]
  middle:
    base: [0.049, -0.0095, 0.0]
    yaw: 0.0
    links: [0.047, 0.0315, 0.026]
    joints:
      - - [middle_mcp_abd,  [0, 0, 1],  abd,  -0.35, 0.35, 0.00]
        - [middle_mcp_flex, [0, -1, 0], flex, -0.30, 1.60, 0.35]
      - - [middle_pip,      [0, -1, 0], pip,   0.00, 1.75, 0.35]
      - - [middle_dip,      [0, -1, 0], dip,   0.00, 1.40, 0.25]
  ring:
    base: [0.046, 0.0095, 0.0]
    yaw: -0.04
    links: [0.047, 0.0315, 0.026]
    joints:
      - - [ring_mcp_abd,  [0, 0, 1],  abd,  -0.35, 0.35, 0.00]
        - [ring_mcp_flex, [0, -1, 0], flex, -0.30, 1.60, 0.35]
      - - [ring_pip,      [0, -1, 0], pip,   0.00, 1.75, 0.35]
      - - [ring_dip,      [0, -1, 0], dip,   0.00, 1.40, 0.25]
  little:
    base: [0.040, 0.0285, 0.0]
    yaw: -0.08
    links: [0.047, 0.0315, 0.026]
    # the little finger's CMC joint sits near the wrist and cups the ulnar side of the palm
    cmc: {name: little_cmc, pos: [-0.030, 0.030, 0.0], axis: [1, 0.12, 0], servo: cmc, lower: 0.0, upper: 0.60, nominal: 0.10}
    joints:
      - - [little_mcp_abd,  [0, 0, 1],  abd,  -0.35, 0.35, 0.00]
        - [little_mcp_flex, [0, -1, 0], flex, -0.30, 1.60, 0.35]
      - - [little_pip,      [0, -1, 0], pip,   0.00, 1.75, 0.35]
      - - [little_dip,      [0, -1, 0], dip,   0.00, 1.40, 0.25]
