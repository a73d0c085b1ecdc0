# @package _global_
# Accuracy against bits, searched instead of gridded: a multi-objective Optuna study
# (hydra-optuna-sweeper) over the penalty weight lambda (log scale) and the levels M, maximizing
# validation accuracy and minimizing expected bits per edge. Sender and schedule are those of
# cora_penalty (plain sender, receiver_offset 0; the penalty starts after 100 epochs and ramps in
# over 100, and models are selected among epochs at the full lambda). The Pareto
# front (params and values of the non-dominated trials) lands in <sweep dir>/optimization_results.yaml,
# each trial's run in <sweep dir>/<num>_<params>/ as usual.
# Run: dcomm experiment=cora_optuna            (add launcher=joblib to run 2 trials at once)
defaults:
  - override /channel: discrete
  - override /hydra/sweeper: optuna
  - override /hydra/sweeper/sampler: tpe
  - _self_
objectives: [val_acc, expected_bits_per_edge]   # what each trial returns, in the order of the directions
model:
  hidden: 8
loss:
  delay: 100
  ramp: 100
hydra:
  mode: MULTIRUN
  sweep:
    dir: outputs/sweeps/cora_optuna
  sweeper:
    direction: [maximize, minimize]
    n_trials: 40        # trials in all (each a full Cora run with early stopping)
    n_jobs: 2           # trials asked for at once: what launcher=joblib (n_jobs 2) runs in parallel
    sampler:
      seed: 0           # the same seed asks for the same trials
      n_startup_trials: 10   # random trials before TPE models the front
    params:
      loss.lam: tag(log, interval(1e-4, 3))
      channel.levels: choice(2, 4, 8, 16)
