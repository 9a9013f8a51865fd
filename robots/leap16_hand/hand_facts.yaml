# Facts table for the 16-DoF test hand (a LEAP-like four fingers plus thumb, 3 + 3 + 3 + 3 + 4 joints), the
# only input of tools/make_hand.py for robots/leap16_hand/. It exists to test that the library takes hands
# that differ from the default one in every way the loader must handle:
# - 16 joints with their own names (th_*, if_*, mf_*, rf_*, pf_*), no fingertip pad shapes;
# - fingertips whose collision geometry is a convex mesh (meshes/*.obj), not capsules and spheres;
# - a palm body frame that is not palm-up: frame_rotation writes the palm's contents in a frame where the
#   fingers point along +y and the palm faces -x (as in many vendor files); HandSpec.palm_frame
#   (robots/leap16_hand/hand.yaml) tells the loader how to mount it palm-up.
# Positions below are in the palm-up frame (palm faces +z, fingers along +x, thumb on -y) and are rotated
# by the generator. Lengths in metres, angles in radians, torques in N·m.
name: leap16_hand
num_joints: 16
palm_name: palm_link
frame_rotation: [0.5, -0.5, -0.5, 0.5]   # (w, x, y, z) = Rz(90°)·Rx(-90°): x -> +y, z -> -x
fingertip: mesh
density: 1000.0
palm:
  half_size: [0.05, 0.05, 0.012]
  mass: 0.4
link_radius: 0.0095
pad_radius: 0.0095           # unused with mesh fingertips (the generator reads it for pad spheres)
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
