# @package _global_
# Sweep jobs one after another in the dcomm process (Hydra's basic launcher).
defaults:
  - override /hydra/launcher: basic
