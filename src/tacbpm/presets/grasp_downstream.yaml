# Grasp-to-AnyPose downstream PPO (TacBPM residual latent on the arm-hand prior, and the raw-action baseline
# with the same settings): the paper's downstream PPO settings (downstream_paper), success moves on to the next
# goal, and no object angular-velocity penalty.
#   tacbpm-train --preset grasp_downstream --object small_hammer --prior runs/GraspAnyPose/<distill>/prior.pt --device cuda:0
#   tacbpm-train --preset grasp_downstream --object small_hammer --variant scratch --device cuda:0
base: downstream_paper
task: GraspAnyPose
env:
  reward: {object_ang_vel_l2: 0.0}
