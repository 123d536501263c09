# python evaluate.py method=teacher scene=validation
# python evaluate.py checkpoint=RUN_DIR scene=validation   (or eval.scenes_file=PATH)
defaults:
  - scene: validation    # the scenes to evaluate on
  - control: default
  - teacher: default
  - eval: default
  - planner: none       # planner=ompl: the global planner of tric.runs.planning
  - robot: lwa3_sdh   # after the groups a robot file may override (conf/robot/panda.yaml: scene, eval)
  - logger: tensorboard
  - _self_

method: null       # teacher (a built-in method) when no checkpoint is given
checkpoint: null   # a training run directory (or its checkpoint.pt)
threads: 1
hydra:
  job:
    name: evaluate   # the log file is evaluate.log, also under tric-evaluate
  run:               # unique_dir: created exclusively, _2, _3, ... when a run of the same second has it (tric.runs.guard)
    dir: ${unique_dir:outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}${tric_name:${hydra.overrides.task},_}}
  sweep:
    dir: ${unique_dir:multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}}
