# python train.py [overrides]: train a method on the training scenes, evaluate it, print the table.
defaults:
  - scene: grid          # training scenes (grid: the paper's 27 demonstrations)
  - data: default
  - features: default
  - model: tric
  - loss: default
  - train: default
  - control: default
  - teacher: default
  - eval: default
  - planner: none       # planner=ompl: the global planner of tric.runs.planning
  - robot: lwa3_sdh   # after the groups a robot file may override (conf/robot/panda.yaml: scene, eval)
  - logger: tensorboard
  - experiment: null
  - override hydra/launcher: joblib   # -m sweeps run locally in parallel; hydra/launcher=submitit_slurm on a cluster
  - _self_

seed: 0          # training seed (cost / policy initialisation)
hydra:            # sweeps: joblib runs one job per core (hydra.launcher.n_jobs=N to change)
  job:
    name: train   # the log file is train.log, also under tric-train
  run:            # named from the overrides (tric.core.paths.run_name: TensorBoard's run names); unique_dir: created
                  # exclusively, _2, _3, ... when a run of the same second has it (tric.runs.guard)
    dir: ${unique_dir:outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}${tric_name:${hydra.overrides.task},_}}
  sweep:
    dir: ${unique_dir:multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}}
    subdir: ${hydra.job.num}${tric_name:${hydra.overrides.task},_}

threads: 1       # torch intra-op threads of the rollouts (1: small batched steps run faster without thread hand-offs); the L-BFGS training: train.threads
