# @package _global_
# Thesis Table 3: accuracy and bits per edge by penalty weight lambda, M in 16 and 8 (plain sender with
# receiver_offset 0; lambda > 0 starts after 100 epochs and ramps in over 100), plus the real-valued
# baselines with 8 and 1 features per head and the discrete M=16 message shortened to 4 and 2 per
# head. The thesis's lambda grid ends at 0.1; 0.3, 1 and 3 extend it, because here the penalty is a
# mean over elements (eq. 8).
# Run: dcomm experiment=cora_penalty
hydra:
  mode: MULTIRUN
  sweep:
    dir: outputs/sweeps/cora_penalty
  sweeper:
    params:
      arm: m16_lam0,m16_lam1e-6,m16_lam1e-5,m16_lam1e-4,m16_lam1e-3,m16_lam5e-3,m16_lam1e-2,m16_lam5e-2,m16_lam1e-1,m16_lam0.3,m16_lam1,m16_lam3,m8_lam0,m8_lam1e-6,m8_lam1e-5,m8_lam1e-4,m8_lam1e-3,m8_lam5e-3,m8_lam1e-2,m8_lam5e-2,m8_lam1e-1,m8_lam0.3,m8_lam1,m8_lam3,real8,real1,m16_h4,m16_h2,m16_h4_lam1e-1,m16_h4_lam0.3,m16_h4_lam1
      seed: range(5)
