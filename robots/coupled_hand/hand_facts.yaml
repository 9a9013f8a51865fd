# Facts table for the tendon-coupled test hand, the only input of tools/make_hand.py for robots/coupled_hand/:
# the 16 joints of robots/leap16_hand (palm-up, pad spheres) with each finger's distal joint (if_dip, mf_dip,
# rf_dip, pf_dip) coupled to its middle joint by a fixed tendon held at zero length by an <equality> and no
# motor of its own: 16 joints, 12 motors. It tests that joints without a motor stay passive.
name: coupled_hand
num_joints: 16
palm_name: palm_link
couplings: {if_dip: if_pip, mf_dip: mf_pip, rf_dip: rf_pip, pf_dip: pf_pip}
density: 1000.0
palm:
  half_size: [0.05, 0.05, 0.012]
  mass: 0.4
link_radius: 0.0095
pad_radius: 0.0100
pad_friction: 1.0
link_friction: 0.8
servo:
  abd:  {kp: 3.0, kv: 0.12, torque: 0.9, armature: 0.004, damping: 0.02}
  flex: {kp: 4.5, kv: 0.16, torque: 1.4, armature: 0.004, damping: 0.02}
  pip:  {kp: 3.5, kv: 0.12, torque: 1.0, armature: 0.003, damping: 0.02}
  dip:  {kp: 2.5, kv: 0.09, torque: 0.6, armature: 0.002, damping: 0.02}
  cmc:  {kp: 5.0, kv: 0.20, torque: 2.0, armature: 0.006, damping: 0.03}
fingers:
  th:
    base: [-0.02, -0.045, -0.006]
    yaw: -0.70
    roll: -1.5708
    links: [0.06, 0.042, 0.034]
    link_names: [meta, prox, dist]
    joints:
      - - [th_cmc_flex, [0, -1, 0], cmc,  -0.40, 1.20, 0.35]
        - [th_cmc_abd,  [0, 0, -1], cmc,   0.00, 1.40, 0.70]
      - - [th_mcp,      [0, -1, 0], flex, -0.30, 1.20, 0.30]
      - - [th_ip,       [0, -1, 0], dip,  -0.30, 1.50, 0.30]
  if:
    base: [0.05, -0.033, 0.0]
    yaw: 0.05
    links: [0.05, 0.035, 0.032]
    link_names: [prox, mid, dist]
    joints:
      - - [if_mcp, [0, -1, 0], flex, -0.30, 1.60, 0.35]
      - - [if_pip, [0, -1, 0], pip,   0.00, 1.75, 0.35]
      - - [if_dip, [0, -1, 0], dip,   0.00, 1.40, 0.25]
  mf:
    base: [0.053, -0.011, 0.0]
    links: [0.05, 0.035, 0.032]
    link_names: [prox, mid, dist]
    joints:
      - - [mf_mcp, [0, -1, 0], flex, -0.30, 1.60, 0.35]
      - - [mf_pip, [0, -1, 0], pip,   0.00, 1.75, 0.35]
      - - [mf_dip, [0, -1, 0], dip,   0.00, 1.40, 0.25]
  rf:
    base: [0.05, 0.011, 0.0]
    yaw: -0.04
    links: [0.05, 0.035, 0.032]
    link_names: [prox, mid, dist]
    joints:
      - - [rf_mcp, [0, -1, 0], flex, -0.30, 1.60, 0.35]
      - - [rf_pip, [0, -1, 0], pip,   0.00, 1.75, 0.35]
      - - [rf_dip, [0, -1, 0], dip,   0.00, 1.40, 0.25]
  pf:
    base: [0.045, 0.033, 0.0]
    yaw: -0.09
    links: [0.045, 0.032, 0.03]
    link_names: [prox, mid, dist]
    joints:
      - - [pf_mcp, [0, -1, 0], flex, -0.30, 1.60, 0.35]
      - - [pf_pip, [0, -1, 0], pip,   0.00, 1.75, 0.35]
      - - [pf_dip, [0, -1, 0], dip,   0.00, 1.40, 0.25]
