# Freed et al.'s asymmetric bit flips: 0 -> 1 with probability 0.10, 1 -> 0 with 0.05.
defaults:
  - freed_schema
  - _self_
name: freed
flip: 0.0
flip_01: 0.10
flip_10: 0.05
erase: 0.0
delay: 0
hold: false            # execution only (dcomm-eval --hold): an erased message reads as the last intact one
