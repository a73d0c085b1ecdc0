defaults:
  - gridnav_schema
  - override /model: ffcomm
  - _self_
name: gridnav
target_ratio: 1.2
