# The zoo's policies (tools/zoo.py add): where each came from and how it scored.
teacher_sphere_0.5:
  card: NVIDIA H100 80GB HBM3
  commit: d0ef2e2
  env_steps: 45875200
  eval:
    attempts: 1000
    command: tools/ab_teacher.py (cfg/ab/teachers.yaml variant recipe), seed 0
    drop: 0.04
    'on': NVIDIA H100 80GB HBM3
    steps: 19.827
    success: 0.953
    success_ci: 0.013117511410324755
    wilson_95:
    - 0.9380600619184715
    - 0.9644728948936155
  file: teacher_sphere_0.5.pt
  kind: teacher
  object: sphere_0.5
  sha256: e77eca217882eb8c63e407cb043b66fb55f711ea01aaf8fd99301e7b0bdff5b0
  task: InHandAnyPose
  train_command: train.py --preset /tmp/runs/ab/recipe/preset.yaml --object sphere_0.5
    --device cuda:0 --log-root /tmp/runs/ab/recipe --name recipe --seed 0 --agent.max-env-steps
    45875200 --agent.max-wall-time 444 --no-progress
  train_minutes: 8.1
teachers_spheres/teacher_sphere_0.3:
  card: NVIDIA H200
  commit: 55257214bfd0805c8535315254fec09a8b054ca2
  env_steps: 26214400
  eval:
    attempts: 1000
    command: tacbpm-eval --checkpoint zoo/teachers_spheres/teacher_sphere_0.3.pt --objects
      sphere_0.3 --episodes 1000 --num-envs 1000 --device cuda:0
    drop: 0.104
    'on': NVIDIA H200
    steps: 40.84
    success: 0.826
    success_ci: 0.023497449189220518
    wilson_95:
    - 0.8012673037329014
    - 0.8482376497345165
  file: teachers_spheres/teacher_sphere_0.3.pt
  kind: teacher
  object: sphere_0.3
  sha256: c0fc772cd44679ef604dbd9a7797f767518be449ea6d9f89600d5ccda94c4f51
  substeps: 6
  task: InHandAnyPose
  train_command: python tools/campaign.py run teachers-03-07 (cfg/campaign/units.yaml)
  train_minutes: 4.7
teachers_spheres/teacher_sphere_0.7:
  card: NVIDIA H200
  commit: 55257214bfd0805c8535315254fec09a8b054ca2
  env_steps: 26214400
  eval:
    attempts: 1000
    command: tacbpm-eval --checkpoint zoo/teachers_spheres/teacher_sphere_0.7.pt --objects
      sphere_0.7 --episodes 1000 --num-envs 1000 --device cuda:0
    drop: 0.026
    'on': NVIDIA H200
    steps: 23.427
    success: 0.967
    success_ci: 0.01107200513005662
    wilson_95:
    - 0.9540187355329184
    - 0.9764070720415732
  file: teachers_spheres/teacher_sphere_0.7.pt
  kind: teacher
  object: sphere_0.7
  sha256: 8e91a93fb5e460578c2f234586672fcd5fe0d8b6116a41ab94df8e0c60d35993
  substeps: 6
  task: InHandAnyPose
  train_command: python tools/campaign.py run teachers-03-07 (cfg/campaign/units.yaml)
  train_minutes: 4.7
