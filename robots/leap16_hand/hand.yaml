# HandSpec of the 16-DoF test hand (tacbpm-grasps --robot robots/leap16_hand/hand.yaml; tacbpm_tasks.load_hand_spec).
# Its palm body's frame is not palm-up (see hand_facts.yaml): palm_frame says where the tasks' palm frame is in it
# (x, y, z, qx, qy, qz, qw): x towards the fingers = the body's +y, z out of the palm = the body's -x.
path: hand.xml
joint_names: [th_cmc_flex, th_cmc_abd, th_mcp, th_ip, if_mcp, if_pip, if_dip, mf_mcp, mf_pip, mf_dip, rf_mcp, rf_pip, rf_dip, pf_mcp, pf_pip, pf_dip]
fingertip_bodies: [th_dist, if_dist, mf_dist, rf_dist, pf_dist]
palm_body: palm_link
palm_frame: [0.0, 0.0, 0.0, -0.5, -0.5, 0.5, 0.5]
nominal_q: [0.35, 0.7, 0.3, 0.3, 0.35, 0.35, 0.25, 0.35, 0.35, 0.25, 0.35, 0.35, 0.25, 0.35, 0.35, 0.25]
