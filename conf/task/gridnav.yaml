# @package _global_
# Two-robot grid navigation with hidden goals (TorchRL env, A2C): each robot sees its own cell and
# the OTHER robot's goal, so the team only succeeds if the robots tell each other where to go.
# Selects env: gridnav, model: ffcomm and train: a2c (command-line choices still win).
# Run: dcomm task=gridnav channel=discrete channel.levels=16
defaults:
  - /task/gridnav_schema@task
  - override /env: gridnav
  - override /model: ffcomm
  - override /train: a2c
  - _self_
task:
  name: gridnav
  target_ratio: 1.2     # metrics.steps_to_target: first eval point whose mean episode length is
                        # <= target_ratio x the mean oracle length (max Manhattan start-goal distance)
  stop_at_target: false # end training (then evaluate) once the target has held at two eval points in a row
env:
  num_envs: 256         # 256 envs x train.steps_per_update (8) = 2048 env steps per update
