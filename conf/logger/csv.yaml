# TorchRL's CSVLogger only: <run>/logs/csv/scalars/<name>.csv (step,value per line), texts/hparams*.txt.
defaults:
  - csv_schema
  - _self_
name: csv
