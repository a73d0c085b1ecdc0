# TorchRL's CSVLogger (always, <run>/logs/csv/) plus TensorBoard event files (<run>/logs/tensorboard/);
# view with `tensorboard --logdir outputs --host 127.0.0.1`.
defaults:
  - tensorboard_schema
  - _self_
name: tensorboard
