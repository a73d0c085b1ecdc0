# @package _global_
# VMAS multi-agent tasks whose agents talk only through the dcomm channel (TorchRL, A2C or PPO).
# Selects env: vmas, model: mlpcomm and train: a2c (command-line choices still win).
# Run: dcomm task=vmas env.scenario=simple_reference channel=discrete channel.levels=16
defaults:
  - /task/vmas_schema@task
  - override /env: vmas
  - override /model: mlpcomm
  - override /train: a2c
  - _self_
task:
  name: vmas
train:
  env_steps: 1000000
  eval_every: 51200
