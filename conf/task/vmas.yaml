# @package _global_
# Multi-agent tasks whose agents talk only through the dcomm channel (TorchRL, A2C or PPO): a VMAS scenario
# (env=vmas, the default), a PettingZoo parallel env (env=pettingzoo) or your own (env=factory).
# Selects env: vmas, model: mlpcomm and train: a2c (command-line choices still win).
# Run: dcomm task=vmas env.scenario=simple_reference channel=discrete channel.levels=16
#      dcomm task=vmas env.scenario=navigation env.kwargs.n_agents=4 channel=discrete channel.levels=16
#      dcomm task=vmas env=pettingzoo env.scenario=simple_speaker_listener_v4 channel=discrete
#      dcomm task=vmas env=factory env.factory=factory_env.envs:make_env   (PYTHONPATH=examples)
defaults:
  - /task/vmas_schema@task
  - override /env: vmas
  - override /model: mlpcomm
  - override /train: a2c
  - _self_
task:
  name: vmas
train:                  # PPO for the VMAS tasks (why: docs/design.md, "VMAS without its own communication")
  algo: ppo
  ppo_epochs: 16          # full-batch passes over each batch of num_envs x steps_per_update env steps
  steps_per_update: 32
  lr: 5.0e-4
  gamma: 0.9
  lmbda: 0.9
  entropy_coeff: 0.0
  normalize_advantage: true
  env_steps: 6000000
  lr_anneal: true          # the learning rate decays linearly to 0 at env_steps (docs/design.md)
  eval_every: 204800
