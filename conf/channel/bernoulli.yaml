# RCL: Bernoulli bits sampled from sigmoid logits, trained by policy gradient (RL tasks only).
defaults:
  - bernoulli_schema
  - _self_
name: bernoulli
bits: 40                # message length in bits
