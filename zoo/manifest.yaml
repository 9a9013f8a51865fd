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
