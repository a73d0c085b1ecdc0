# A perfect link: no faults (the group then drops out of a run's effective config).
defaults:
  - none_schema
  - _self_
name: none
flip: 0.0
flip_01: 0.0
flip_10: 0.0
erase: 0.0
delay: 0
hold: false            # execution only (dcomm-eval --hold): an erased message reads as the last intact one
