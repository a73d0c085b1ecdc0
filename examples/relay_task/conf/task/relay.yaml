# @package _global_
# A sender sees one of task.items items and must name it to a receiver through the channel.
# Run: DCOMM_PLUGINS=relay_task dcomm task=relay channel=discrete channel.levels=4
defaults:
  - /task/relay_schema@task
  - override /model: relay
  - override /train: relay
  - _self_
task:
  name: relay
  items: 16             # how many items the sender may have to name
