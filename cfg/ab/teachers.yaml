# Teacher A/B variants for tools/ab_teacher.py: each is the base preset plus its overrides, trained to the same
# env-step budget on one GPU and evaluated with the protocol. Results: results/ab/teachers.md.
preset: teacher_sphere
object: sphere_0.5
env_steps: 45875200       # 350 iterations of 8192 worlds x 16 steps: the 2c4b137 reference teacher's budget
eval_episodes: 1000
eval_envs: 1000
variants:
  recipe: {}                                                # the preset as it is
  no-reward-scale: {agent: {reward_scale: 1.0}}             # raw reward units under the value clip
  no-dist-inv: {env: {reward: {object_rot_dist_inv: 0.0}}}  # progress + bonus only (potential-based shaping)
  one-goal-episodes:                                        # 2c4b137's episodes: success ends the episode
    env: {termination: {continue_after_success: false, episode_length: 100}}
  no-curriculum: {env: {curriculum: {enabled: false}}}      # SO(3) goals and 0.2 rad from the start
  njmax256:                                                 # +10 % bare physics on an H100; in the preset since
    env: {sim: {njmax: 256}}                                #   its row matched recipe's (then without it)
  njmax-newton:                                             # Newton's constraint-row estimate (1320 per world)
    env: {sim: {njmax: null}}
  noground:                                                 # +7 % bare physics on an H100
    env: {sim: {ground_plane: false}}
  substeps8:                                                # 8 physics substeps per 50 ms control step (10 now)
    env: {sim: {substeps: 8}}
  substeps6:                                                # 6: the CPU hold test still holds every cached grasp
    env: {sim: {substeps: 6}}                               #   (results/hold_cpu_variants.json)
  iters10:                                                  # no gain on an H100; MuJoCo warns of worlds at the cap
    env: {sim: {solver_iterations: 10, ls_iterations: 10}}
