# A binary symmetric channel: every bit of a frame flips with probability faults.flip.
defaults:
  - bsc_schema
  - _self_
name: bsc
flip: 0.05
flip_01: 0.0
flip_10: 0.0
erase: 0.0
delay: 0
hold: false            # execution only (dcomm-eval --hold): an erased message reads as the last intact one
