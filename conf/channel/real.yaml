# Real-valued messages: 32-bit floats, identity channel.
defaults:
  - real_schema
  - _self_
name: real
