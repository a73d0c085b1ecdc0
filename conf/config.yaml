# dcomm: the composed run. Pick one option per group; override any key on the command line,
# e.g.  dcomm channel=discrete channel.levels=8 loss.lam=1e-3 seed=1      (dcomm --help lists them)
defaults:
  - channel: discrete   # how messages travel: real | discrete | gumbel | bernoulli | none
  - loss: length        # task loss + lam * length penalty
  - model: gat          # the network that sends and receives: gat | gcn | sage (graph task), ffcomm, mlpcomm (RL)
  - train: cora         # optimizer and schedule
  - env: null           # RL environment (task=gridnav selects env: gridnav)
  - faults: none        # faults on every link in training: none | bsc (faults.flip=p) | freed
  - teacher: null       # graph task: distil a trained teacher's predictions (teacher=real)
  # task comes after the groups it may override (Hydra reads a defaults list bottom-up):
  # task=gridnav selects env: gridnav, model: ffcomm, train: a2c
  - task: cora          # what is learned: cora (GAT on a graph: citation, synthetic or your own) | gridnav (two robots, RL)
  - arm: null           # a named combination of keys, e.g. arm=m2_wide (presets list their arms as keys)
  - logger: wandb       # tracking: wandb (CSV + wandb, offline) | tensorboard (CSV + TensorBoard) | csv
  - launcher: local     # how sweep jobs run: local (one after another) | joblib | ray | slurm
  - _self_
  - experiment: null    # a sweep preset: cora_levels | cora_penalty | cora_optuna | grid_channels | grid_capacity
  - override hydra/help: dcomm   # dcomm --help (conf/hydra/help/dcomm.yaml)

seed: 0                 # seeds torch; the same seed gives the same metrics on CPU
objectives: null        # metrics.json keys returned to an optimizing sweeper (experiment=cora_optuna),
                        # in the order of its directions; null: the job returns the whole metrics dict

resume: null            # null: a sweep skips finished jobs and resumes interrupted ones, a single run starts
                        # fresh; true: a single run continues the newest interrupted run of the same
                        # overrides (same config); false: always start fresh (earlier files -> superseded/)
progress: null          # tqdm progress bar on stderr; null: only when stderr is a terminal and CI is unset

data:
  root: outputs/data    # writable data root (PyG writes <root>/<Name>/processed here)
  seed_dir: null        # where raw Planetoid files are copied from; null: ../shared/data/planetoid if present
  verify: true          # check raw files against <Name>.sha256

hydra:
  run:
    dir: outputs/runs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${hydra.job.override_dirname}
  sweep:
    dir: outputs/sweeps/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
  job:
    chdir: false
    config:
      override_dirname:
        kv_sep: "="
        item_sep: ","
        # where a job ran and where its data lives do not change what it computes (and paths
        # would nest the folder name)
        # resume, progress and the logger only say how a job is run and tracked (dcomm/runs.py)
        exclude_keys: [launcher, data.root, data.seed_dir, resume, progress, logger, logger.mode]
