# HandSpec of the mimic-joint URDF test hand (tools/make_hand.py; tacbpm_tasks.load_hand_spec). Its four distal
# joints (if_dip, mf_dip, rf_dip, pf_dip) have no motor: they are left out of joint_names and stay passive,
# following their middle joints through the file's <mimic> elements. 12 actions, student state 3 x (12 + 12 + 20).
path: hand.urdf
joint_names: [th_cmc_flex, th_cmc_abd, th_mcp, th_ip, if_mcp, if_pip, mf_mcp, mf_pip, rf_mcp, rf_pip, pf_mcp, pf_pip]
fingertip_bodies: [th_dist, if_dist, mf_dist, rf_dist, pf_dist]
palm_body: palm_link
nominal_q: [0.35, 0.7, 0.3, 0.3, 0.35, 0.35, 0.35, 0.35, 0.35, 0.35, 0.35, 0.35]
default_kp: 4.0
default_kd: 0.14
default_armature: 0.003
