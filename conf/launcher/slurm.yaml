# @package _global_
# Sweep jobs as Slurm jobs (hydra-submitit-launcher, submitit_slurm); run dcomm on the cluster's
# login node. submitit's logs and pickles go to <sweep dir>/.submitit/<job id>/.
defaults:
  - override /hydra/launcher: submitit_slurm
hydra:
  launcher:
    partition: null         # Slurm partition (null: the cluster's default)
    timeout_min: 60         # wall time per job in minutes
    cpus_per_task: 1        # cores per job; set train.threads to the same number
    mem_gb: 4               # memory per job in GB
    array_parallelism: 64   # jobs of the array running at once
