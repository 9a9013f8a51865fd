# The GPU campaign (tools/campaign.py): the paper's results as a queue of units, each run and landed in one GPU call.
#   python tools/campaign.py next                          # the first unit not yet landed (read from the repo)
#   python tools/campaign.py run UNIT --out $OUT --commit C --minutes-left M   # on the GPU machine
#   python tools/campaign.py land UNIT <files_at>          # what came back -> zoo/, results/, the ledger
# A unit writes only to its output folder (at most 8 files), ends inside `call_seconds`, and refuses to start
# when the caller's GPU minutes left are fewer than its `minutes` (staging excluded). What it lands is final
# (slim policies, rows, curve points); a unit lost mid-way is run again from the start.
# Ledger: results/campaign.md (tools/campaign.py ledger). Unit kinds: ab, bench, teachers, prior, downstream.
call_seconds: 570            # a device call's 600 s less the margin for starting Python and packing $OUT
units:
  - name: substeps6
    kind: ab
    minutes: 7.5
    what: the sphere_0.5 recipe at 6 physics substeps (10 now) at the recipe's 45.9 M env steps, 1000 attempts
    variant: substeps6       # cfg/ab/teachers.yaml
    curve: [99, 199]         # checkpoints also evaluated (1000 attempts each): the learning curve's points
  - name: bench
    kind: bench
    minutes: 4.0
    what: env/physics, train/env (rsl_rl PPO and the batched single teacher) and host syncs at 1024 and 8192 worlds
    worlds: [1024, 8192]
    steps: 30
  - name: bench-taxels
    kind: bench
    minutes: 3.0
    what: env steps/s with and without the fingertip taxel grids at 1024 and 8192 worlds, memory per 1k worlds
    worlds: [1024, 8192]
    steps: 30
    taxels: true             # tools/bench_env.py --taxels: every row also with tactile.taxels on
    train_iterations: 0      # the env only
    prefix: bench_taxels     # results/bench_taxels_<card>_<commit>.json
  # Two sphere teachers per unit in one batched run (2 x 4096 worlds: physics saturates near 8192 worlds), each
  # to the recipe's measured budget (26.2 M env steps: 93.6 % at 10 substeps, results/ab/curve.csv).
  # `substeps` follows the substeps6 unit: 6 if its success is within 2 points of the recipe's, else 10.
  - &teachers
    name: teachers-03-07
    kind: teachers
    minutes: 8.5
    what: sphere teachers 0.3 and 0.7 (2 x 4096 worlds, 26.2 M env steps each), 1000 attempts each
    objects: [sphere_0.3, sphere_0.7]
    worlds: 8192
    env_steps_per_teacher: 26214400
    substeps: {from: substeps6, base: recipe, within_points: 2.0, then: 6, otherwise: 10}
    curve_every: 100         # iterations between the learning curve's points (evaluated while time is left)
  - <<: *teachers
    name: teachers-04-08
    what: sphere teachers 0.4 and 0.8 (2 x 4096 worlds, 26.2 M env steps each), 1000 attempts each
    objects: [sphere_0.4, sphere_0.8]
  - <<: *teachers
    name: teachers-05-09
    what: sphere teachers 0.5 and 0.9 (2 x 4096 worlds, 26.2 M env steps each), 1000 attempts each
    objects: [sphere_0.5, sphere_0.9]
  - <<: *teachers
    name: teachers-06-10
    what: sphere teachers 0.6 and 1.0 (2 x 4096 worlds, 26.2 M env steps each), 1000 attempts each
    objects: [sphere_0.6, sphere_1.0]
  # The priors, distilled from the eight zoo teachers (the pipeline's fast budget: 150 iterations of 8192 worlds),
  # each evaluated on the seen sphere scales and the unseen ones (Table II's prior rows).
  - &prior
    name: prior-tactile
    kind: prior
    minutes: 9.0
    what: the tactile latent prior from zoo/teachers_spheres (150 iterations, 8192 worlds), seen and unseen spheres
    teachers: zoo/teachers_spheres
    worlds: 8192
    iterations: 150
    table: sphere-generalist
    eval_objects: [sphere_0.3, sphere_0.4, sphere_0.5, sphere_0.6, sphere_0.7, sphere_0.8, sphere_0.9, sphere_1.0,
                   sphere_1.1, sphere_1.2]
    eval_seconds: 240
  - <<: *prior
    name: prior-no-tactile
    what: the no-tactile latent prior (tactile channels zeroed), same budget and evaluation
    no_tactile: true
  # Downstream (Table III): residual-latent PPO on the zoo's tactile prior, its frozen-decoder ablation and PPO
  # from scratch, 200 iterations of 8192 worlds each (the pipeline's fast budget), 1000 attempts on the object.
  - &downstream
    name: block_03-main
    kind: downstream
    minutes: 6.0
    what: TacBPM (residual latent on the tactile prior, decoder finetuned) on block_03
    object: block_03
    variant: main
    prior: zoo/priors/prior-tactile.pt
    worlds: 8192
    iterations: 200
    table: transfer
    eval_objects: [block_03]
  - <<: *downstream
    name: block_03-frozen-decoder
    what: the frozen-decoder ablation on block_03
    variant: frozen-decoder
  - <<: *downstream
    name: block_03-scratch
    what: PPO from scratch (the teachers' action head, no prior) on block_03
    variant: scratch
    prior: null
  - <<: *downstream
    name: multi-main
    what: TacBPM on the five-object Multi set
    object: multi
    eval_objects: [multi]
  - <<: *downstream
    name: multi-frozen-decoder
    what: the frozen-decoder ablation on Multi
    object: multi
    variant: frozen-decoder
    eval_objects: [multi]
  - <<: *downstream
    name: multi-scratch
    what: PPO from scratch on Multi
    object: multi
    variant: scratch
    prior: null
    eval_objects: [multi]
  # The single-scale prior for the single-scale baseline: distilled from the sphere_1.0 teacher alone.
  - <<: *prior
    name: prior-single-scale
    what: a tactile prior distilled from the sphere_1.0 teacher alone (the single-scale baseline's), same budget
    only: sphere_1.0
  # Table III's other rows on block_03 and Multi: the no-tactile ablation and the baselines (docs/training.md's variants).
  - <<: *downstream
    name: block_03-no-tactile
    what: the no-tactile ablation (residual latent on the no-tactile prior, tactile zeroed for the critic too)
    variant: no-tactile
    prior: zoo/priors/prior-no-tactile.pt
  - <<: *downstream
    name: block_03-action-residual
    what: the action-residual baseline (a joint-space residual on the tactile prior's decoded action)
    variant: action-residual
  - <<: *downstream
    name: block_03-pretrained-actor
    what: the pretrained baseline (the sphere_1.0 teacher's actor finetuned, privileged inputs zeroed)
    variant: pretrained-actor
    prior: null
    pretrained: zoo/teachers_spheres/teacher_sphere_1.0.pt
  - <<: *downstream
    name: block_03-single-scale
    what: the single-scale baseline (residual latent on the prior of the sphere_1.0 teacher alone)
    variant: single-scale
    prior: zoo/priors/prior-single-scale.pt
  - <<: *downstream
    name: multi-no-tactile
    what: the no-tactile ablation on Multi
    object: multi
    variant: no-tactile
    prior: zoo/priors/prior-no-tactile.pt
    eval_objects: [multi]
  - <<: *downstream
    name: multi-action-residual
    what: the action-residual baseline on Multi
    object: multi
    variant: action-residual
    eval_objects: [multi]
  - <<: *downstream
    name: multi-pretrained-actor
    what: the pretrained baseline on Multi
    object: multi
    variant: pretrained-actor
    prior: null
    pretrained: zoo/teachers_spheres/teacher_sphere_1.0.pt
    eval_objects: [multi]
  - <<: *downstream
    name: multi-single-scale
    what: the single-scale baseline on Multi
    object: multi
    variant: single-scale
    prior: zoo/priors/prior-single-scale.pt
    eval_objects: [multi]
