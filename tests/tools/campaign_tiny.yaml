# A CPU-sized queue for tests/tools/test_campaign.py: the real kinds at a few worlds and iterations.
call_seconds: 900
units:
  - name: ab-tiny
    kind: ab
    minutes: 1.0
    what: the tiny A/B variant
    variant: substeps6
    variants_file: tests/tools/ab_tiny.yaml
    curve: [0]
  - name: teachers-tiny
    kind: teachers
    minutes: 1.0
    what: two tiny sphere teachers
    objects: [sphere_0.3, sphere_0.7]
    worlds: 8
    env_steps_per_teacher: 128
    eval_attempts: 4
    substeps: {from: substeps6, base: recipe, within_points: 2.0, then: 6, otherwise: 10}
    curve_every: 1
  - name: prior-tiny
    kind: prior
    minutes: 1.0
    what: a tiny tactile prior from the landed tiny teachers
    teachers: zoo/teachers_spheres
    preset: distill_paper
    worlds: 4
    iterations: 1
    table: sphere-generalist
    eval_objects: [sphere_0.3, sphere_1.1]
    eval_attempts: 2
    eval_seconds: 60
  - name: downstream-tiny
    kind: downstream
    minutes: 1.0
    what: a tiny TacBPM policy on block_03 with the tiny prior
    object: block_03
    variant: main
    prior: zoo/priors/prior-tiny.pt
    preset: null
    worlds: 4
    iterations: 1
    table: transfer
    eval_objects: [block_03]
    eval_attempts: 2
  - name: eval-tiny
    kind: eval
    minutes: 1.0
    what: the landed tiny TacBPM policy on a seen and an unseen sphere scale (Table II's layout)
    inputs: [downstream-tiny]
    method: ours
    table: sphere-generalist
    eval_objects: [sphere_0.3, sphere_1.1]
    eval_attempts: 2
  - name: teacher-tiny
    kind: teacher
    minutes: 1.0
    what: a tiny sphere teacher trained over two calls, one iteration each (resumed from the first call's state)
    preset: null
    object: sphere_0.5
    worlds: 4
    iterations: 2
    iterations_per_call: 1
    resumable: true
    table: transfer
    eval_objects: [sphere_0.5]
    eval_attempts: 2
    eval_seconds: 30
  - name: bench-tiny
    kind: bench
    minutes: 1.0
    what: a tiny bench (its landing only)
    worlds: [4]
  - name: smoke-tiny
    kind: smoke
    gate: true
    minutes: 1.0
    what: the GPU smoke's stages (the tests give it their own)
    jobs: 2
  - name: robustness-tiny
    kind: robustness
    minutes: 1.0
    what: the landed tiny TacBPM policy under one perturbation (its landing only)
    inputs: [downstream-tiny]
    eval_objects: [block_03]
    eval_attempts: 2
    perturbations: [obs_delay]
