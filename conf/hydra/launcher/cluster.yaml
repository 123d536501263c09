# SLURM through submitit: python train.py -m experiment=fig5_samples hydra/launcher=cluster hydra.launcher.partition=NAME
defaults:
  - submitit_slurm

partition: null        # your cluster's partition (null: the cluster's default)
timeout_min: 30        # per job
cpus_per_task: 2
mem_gb: 8
nodes: 1
tasks_per_node: 1
array_parallelism: 64  # jobs running at once
