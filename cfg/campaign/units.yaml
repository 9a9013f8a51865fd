# The GPU campaign (docs/campaign.md): the paper's results as a queue of units, each run and landed in one GPU call.
#   python -m tools.campaign next                          # the first unit not yet landed (read from the repo)
#   python -m tools.campaign run UNIT --out $OUT --commit C --minutes-left M   # on the GPU machine
#   python -m tools.campaign land UNIT <files_at>          # what came back -> zoo/, results/, the ledger
# A unit writes only to its output folder (at most 8 files), ends inside `call_seconds`, and refuses to start
# when the caller's GPU minutes left are fewer than its estimate: its `minutes` (staging excluded), scaled by the
# mean measured/estimated ratio of the landed units of its kind. What it lands is final (slim policies, rows,
# curve points); a unit lost mid-way is run again from the start.
# Ledger: results/campaign.md (python -m tools.campaign ledger). Unit kinds: ab, bench, teachers, prior, downstream,
# teacher, eval, smoke. A `gate` unit holds every unit after it until it has landed. Order is dependency order:
# what a unit reads (teachers, prior, pretrained, inputs) lands earlier.
call_seconds: 570            # a device call's 600 s less the margin for starting Python and packing $OUT
# The tracked tree travels with every device call (64 MiB a call): beside it the GPU bundle stages in calls of
# what the tree leaves (../shared/device/gpu-bundle: parts of 64 MiB - 3 MB - the tree), the kernel cache
# (tools/cuda_kernels.py, packed) and the viewer's wheels (.whl: viser, websockets, msgspec) ride with the last. `list`
# and `land` print the calls the tree needs now and once the queue has landed; a test keeps that within
# `staging_calls` (3 calls up to a 16.6 MB tree, 4 up to 28.4 MB, 5 up to 35.6 MB; past 44.1 MB a part would be under
# gpu-bundle's 20 MB and nothing stages). The queue as it stands ends near 32 MB: 5 calls. Moving the baselines' zoo
# files to git history once their tables have landed would make it 4.
gpu_bundle_mb: 136.8         # bundle.tar.* of gpu-bundle for the pinned versions (warp.so alone is 78 MB)
kernels_mb: 1.6              # .cache/cuda-kernels.tar.xz, sm_90: in-hand (pads, taxels), axis, grasp (21.8 MB unpacked)
wheels_mb: 4.1               # .whl: what tacbpm-play's viewer needs and the bundle lacks
staging_calls: 5
# What a unit's landing adds to the tree (MB), measured on CPU at the paper's network sizes in the zoo's formats
# (docs/zoo.md: int8 layers with per-row scales; a downstream policy stores only what it learned over its prior):
# the prior 0.84, a downstream policy with its finetuned decoder 0.57, with a frozen decoder 0.28, the
# action-residual baseline 0.28, PPO from scratch 0.29, the pretrained actor 0.31, a sphere teacher 0.31, the
# arm-hand teacher 0.38, plus tables, configs and (ab units) repacked MCAP logs. The bytes landed units measure
# scale the rest of their kind, as their minutes do.
landed_mb:
  ab: 0.5
  bench: 0.02
  teachers: 0.7
  prior: 0.9
  downstream: 0.62
  downstream/frozen-decoder: 0.33
  downstream/action-residual: 0.33
  downstream/scratch: 0.34
  downstream/pretrained-actor: 0.36
  teacher: 0.45
  eval: 0.01
  robustness: 0.07          # table, CSV and the plot (~60 kB)
  smoke: 1.0                # its table, and the Warp modules the call compiled (results/campaign/kernels/, ~1 MB)
# The paper's tables, each merged from the landed units' own tables into results/tables.md (python -m tools.campaign
# ledger, and every landing): `units` are names or fnmatch patterns, merged in the queue's order; `marks` are the
# paper's figures the table must reach (a method's success on a row, or its Seen / Unseen Avg.). A unit's column
# is its eval `method`, its variant, or its `label` where two units share a variant (the taxel prior's main).
tables:
  - name: Table II
    what: the generalist prior's ablations on seen and unseen sphere scales and unseen shapes (1000 attempts a row)
    layout: sphere-generalist
    units: ["spheres-*-seen", "spheres-*-unseen", "spheres-*-shapes"]
    marks: {ours: {Seen Avg.: 0.956, Unseen Avg.: 0.604}}
  - name: Table III
    what: downstream transfer to block_03 and the five-object Multi set, every method and baseline
    layout: transfer
    units: ["block_03-*", "multi-*"]
    marks: {main: {block_03: 0.786, multi: 0.700}}
  - name: Table IV
    what: Axis-Conditioned Rotation, macro-average signed angle over the six signed axes per object [deg]
    layout: axis
    units: ["axis-*"]
  - name: Table V
    what: Grasp-to-AnyPose on the four unseen tools, success and final position and rotation errors
    layout: grasp
    units: ["small_hammer-*", "blue_brush-*", "staples_marker-*", "mallet_hammer-*"]
units:
  - name: gpu-smoke
    kind: smoke
    gate: true               # `next` picks nothing after it until it has landed (every stage passed)
    minutes: 6.5              # H200, 69eb445: auto-envs 109 s alone (38 modules compiling), the pipeline 291 s one stage
                              # at a time (now --jobs 6), the other stages beside it ~30-60 s each
    what: every stage on CUDA at tiny size (tools/gpu_smoke.py), each under its own time-out; gates the queue
    jobs: 4                  # stages at once (the --num-envs auto stage alone)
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
    inputs: [teachers-03-07, teachers-04-08, teachers-05-09, teachers-06-10]   # all eight, not the first two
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
  - name: robustness-block_03-main
    kind: robustness
    minutes: 7.0              # 26 cells (the nominal one and 9 perturbations at 2-3 levels), one env and 1000 attempts each
    what: tacbpm-eval --robustness of TacBPM on block_03 (1000 attempts a cell)
    inputs: [block_03-main]
    eval_objects: [block_03]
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
  # Table II's downstream rows: PPO from scratch, the no-tactile ablation and TacBPM, each trained on the eight seen
  # sphere scales (`spheres`, strided worlds; the fast budget above) and checked on sphere_0.5; its cells come from
  # eval units, one per method and object group: the seen scales, the unseen scales 1.1 and 1.2, the unseen shapes.
  # (The paper's Unseen Avg. spans both unseen groups: it is the mean over the two groups' per-object rows.)
  - <<: *downstream
    name: spheres-main
    what: TacBPM (residual latent on the tactile prior, decoder finetuned) on the eight seen sphere scales
    object: spheres
    eval_objects: [sphere_0.5]
  - &t2eval
    name: spheres-main-seen
    kind: eval
    minutes: 4.5
    what: Table II, TacBPM on the seen sphere scales 0.3 ... 1.0 (1000 attempts each)
    inputs: [spheres-main]
    method: ours
    table: sphere-generalist
    eval_objects: [sphere_0.3, sphere_0.4, sphere_0.5, sphere_0.6, sphere_0.7, sphere_0.8, sphere_0.9, sphere_1.0]
  - &t2unseen
    <<: *t2eval
    name: spheres-main-unseen
    minutes: 2.0
    what: Table II, TacBPM on the unseen sphere scales 1.1 and 1.2
    eval_objects: [sphere_1.1, sphere_1.2]
  - &t2shapes
    <<: *t2eval
    name: spheres-main-shapes
    minutes: 4.0
    what: Table II, TacBPM on the unseen shapes (block_01, trash_can_01, switch_01, box_01, bottle_03, strawberry)
    eval_objects: [block_01, trash_can_01, switch_01, box_01, bottle_03, strawberry]
  - <<: *downstream
    name: spheres-no-tactile
    what: the no-tactile ablation (residual latent on the no-tactile prior) on the eight seen sphere scales
    object: spheres
    variant: no-tactile
    prior: zoo/priors/prior-no-tactile.pt
    eval_objects: [sphere_0.5]
  - <<: *t2eval
    name: spheres-no-tactile-seen
    what: Table II, the no-tactile ablation on the seen sphere scales
    inputs: [spheres-no-tactile]
    method: no-tactile
  - <<: *t2unseen
    name: spheres-no-tactile-unseen
    what: Table II, the no-tactile ablation on the unseen sphere scales 1.1 and 1.2
    inputs: [spheres-no-tactile]
    method: no-tactile
  - <<: *t2shapes
    name: spheres-no-tactile-shapes
    what: Table II, the no-tactile ablation on the unseen shapes
    inputs: [spheres-no-tactile]
    method: no-tactile
  - <<: *downstream
    name: spheres-scratch
    what: PPO from scratch (the teachers' action head, no prior) on the eight seen sphere scales
    object: spheres
    variant: scratch
    prior: null
    eval_objects: [sphere_0.5]
  - <<: *t2eval
    name: spheres-scratch-seen
    what: Table II, PPO from scratch on the seen sphere scales
    inputs: [spheres-scratch]
    method: scratch
  - <<: *t2unseen
    name: spheres-scratch-unseen
    what: Table II, PPO from scratch on the unseen sphere scales 1.1 and 1.2
    inputs: [spheres-scratch]
    method: scratch
  - <<: *t2shapes
    name: spheres-scratch-shapes
    what: Table II, PPO from scratch on the unseen shapes
    inputs: [spheres-scratch]
    method: scratch
  # Table IV: Axis-Conditioned Rotation (tacbpm-train --preset axis_rotation: object scale, friction, mass, gains,
  # noise, pushes and gravity randomized). One policy per method on the table's six objects together (strided
  # worlds, as Multi: 4 training units, not 24), 200 iterations of 8192 worlds, checked on block_03. Eval units
  # give the other five objects: six signed axes each, 1000 attempts of 20 s per axis; the headline is the
  # macro-average signed angle over the six axes and the drop rate, per object.
  - &axis
    <<: *downstream
    name: axis-main
    minutes: 7.5
    what: TacBPM on Axis-Conditioned Rotation (one policy, six objects, six signed axes), evaluated on block_03
    preset: axis_rotation
    object: trash_can_02,strawberry,bottle_02,block_03,block_08,block_14
    table: axis
    eval_objects: [block_03]
    eval_seconds: 200        # six command rows
  - &axiseval
    name: axis-main-trash_can_02-strawberry
    kind: eval
    minutes: 6.5
    what: Table IV, TacBPM on trash_can_02 and strawberry (six signed axes, 1000 attempts each)
    inputs: [axis-main]
    method: main             # the column of axis-main (its variant) in Table IV
    table: axis
    eval_objects: [trash_can_02, strawberry]
  - &axiseval2
    <<: *axiseval
    name: axis-main-bottle_02-block_08
    what: Table IV, TacBPM on bottle_02 and block_08
    eval_objects: [bottle_02, block_08]
  - &axiseval3
    <<: *axiseval
    name: axis-main-block_14
    minutes: 3.5
    what: Table IV, TacBPM on block_14
    eval_objects: [block_14]
  - <<: *axis
    name: axis-frozen-decoder
    what: the frozen-decoder ablation on Axis-Conditioned Rotation, evaluated on block_03
    variant: frozen-decoder
  - <<: *axiseval
    name: axis-frozen-decoder-trash_can_02-strawberry
    what: Table IV, the frozen-decoder ablation on trash_can_02 and strawberry
    inputs: [axis-frozen-decoder]
    method: frozen-decoder
  - <<: *axiseval2
    name: axis-frozen-decoder-bottle_02-block_08
    what: Table IV, the frozen-decoder ablation on bottle_02 and block_08
    inputs: [axis-frozen-decoder]
    method: frozen-decoder
  - <<: *axiseval3
    name: axis-frozen-decoder-block_14
    what: Table IV, the frozen-decoder ablation on block_14
    inputs: [axis-frozen-decoder]
    method: frozen-decoder
  - <<: *axis
    name: axis-no-tactile
    what: the no-tactile ablation on Axis-Conditioned Rotation, evaluated on block_03
    variant: no-tactile
    prior: zoo/priors/prior-no-tactile.pt
  - <<: *axiseval
    name: axis-no-tactile-trash_can_02-strawberry
    what: Table IV, the no-tactile ablation on trash_can_02 and strawberry
    inputs: [axis-no-tactile]
    method: no-tactile
  - <<: *axiseval2
    name: axis-no-tactile-bottle_02-block_08
    what: Table IV, the no-tactile ablation on bottle_02 and block_08
    inputs: [axis-no-tactile]
    method: no-tactile
  - <<: *axiseval3
    name: axis-no-tactile-block_14
    what: Table IV, the no-tactile ablation on block_14
    inputs: [axis-no-tactile]
    method: no-tactile
  - <<: *axis
    name: axis-scratch
    what: PPO from scratch on Axis-Conditioned Rotation, evaluated on block_03
    variant: scratch
    prior: null
  - <<: *axiseval
    name: axis-scratch-trash_can_02-strawberry
    what: Table IV, PPO from scratch on trash_can_02 and strawberry
    inputs: [axis-scratch]
    method: scratch
  - <<: *axiseval2
    name: axis-scratch-bottle_02-block_08
    what: Table IV, PPO from scratch on bottle_02 and block_08
    inputs: [axis-scratch]
    method: scratch
  - <<: *axiseval3
    name: axis-scratch-block_14
    what: Table IV, PPO from scratch on block_14
    inputs: [axis-scratch]
    method: scratch
  # Table V: Grasp-to-AnyPose on the arm-hand. The rubber-hammer teacher (object scale 0.9 ... 1.1, the grasp_teacher
  # preset) trains to the preset's 5000 iterations (655 M env steps) over as many calls as that takes (~7 min of
  # 8192 worlds each: resumable), the arm-hand prior is distilled from it, then TacBPM and PPO from scratch train
  # on each of the four unseen tools (grasp_downstream), 1024 attempts each (failures as 20 cm, 20 deg).
  - name: grasp-teacher
    kind: teacher
    minutes: 9.0
    what: the rubber-hammer teacher (PPO with privileged state, object scale 0.9 ... 1.1), over as many calls as it takes
    preset: grasp_teacher
    object: rubber_hammer
    worlds: 8192
    iterations: 5000         # the preset's (655 M env steps): each call trains what its time allows
    resumable: true          # a call that ends short lands the teacher so far and the run's state (8.6 MB, with
                             # Adam's) in results/campaign/grasp-teacher/state.tar; the next call resumes it
    table: grasp
    eval_objects: [rubber_hammer]
    eval_attempts: 1024
    eval_seconds: 90
  - <<: *prior
    name: prior-grasp
    what: the arm-hand latent prior distilled from the rubber-hammer teacher (150 iterations, 8192 worlds)
    teachers: zoo/teachers/grasp-teacher.pt
    inputs: [grasp-teacher]
    object: rubber_hammer    # the manifest's: its teacher's object
    table: grasp
    eval_objects: [rubber_hammer]
    eval_attempts: 1024
    eval_seconds: 90
  - &grasp
    <<: *downstream
    name: small_hammer-main
    minutes: 8.0
    what: TacBPM on Grasp-to-AnyPose with small_hammer (residual latent on the arm-hand prior, decoder finetuned)
    preset: grasp_downstream
    object: small_hammer
    prior: zoo/priors/prior-grasp.pt
    table: grasp
    eval_objects: [small_hammer]
    eval_attempts: 1024
    eval_seconds: 90
  - &grasp_scratch
    <<: *grasp
    name: small_hammer-scratch
    what: PPO from scratch (the teachers' action head, no prior) on Grasp-to-AnyPose with small_hammer
    variant: scratch
    prior: null
  - <<: *grasp
    name: blue_brush-main
    what: TacBPM on Grasp-to-AnyPose with blue_brush
    object: blue_brush
    eval_objects: [blue_brush]
  - <<: *grasp_scratch
    name: blue_brush-scratch
    what: PPO from scratch on Grasp-to-AnyPose with blue_brush
    object: blue_brush
    eval_objects: [blue_brush]
  - <<: *grasp
    name: staples_marker-main
    what: TacBPM on Grasp-to-AnyPose with staples_marker
    object: staples_marker
    eval_objects: [staples_marker]
  - <<: *grasp_scratch
    name: staples_marker-scratch
    what: PPO from scratch on Grasp-to-AnyPose with staples_marker
    object: staples_marker
    eval_objects: [staples_marker]
  - <<: *grasp
    name: mallet_hammer-main
    what: TacBPM on Grasp-to-AnyPose with mallet_hammer
    object: mallet_hammer
    eval_objects: [mallet_hammer]
  - <<: *grasp_scratch
    name: mallet_hammer-scratch
    what: PPO from scratch on Grasp-to-AnyPose with mallet_hammer
    object: mallet_hammer
    eval_objects: [mallet_hammer]
  # Beyond the paper: a prior that also reads the fingertip taxel grids (tacbpm-distill --model.tactile taxels, the
  # default 10 x 7 grid per pad) from the same eight teachers and budget, and TacBPM on it on block_03 and Multi,
  # beside the pads prior's rows (block_03-main, multi-main).
  - <<: *prior
    name: prior-taxels
    what: the taxel latent prior (pads and taxel grids) from zoo/teachers_spheres, same budget and evaluation
    tactile: taxels
  - <<: *downstream
    name: block_03-taxels
    label: main-taxels       # its column in Table III, beside the pads prior's main
    what: TacBPM on the taxel prior on block_03 (beside block_03-main)
    prior: zoo/priors/prior-taxels.pt
  - <<: *downstream
    name: multi-taxels
    label: main-taxels       # its column in Table III, beside the pads prior's main
    what: TacBPM on the taxel prior on Multi (beside multi-main)
    object: multi
    prior: zoo/priors/prior-taxels.pt
    eval_objects: [multi]
