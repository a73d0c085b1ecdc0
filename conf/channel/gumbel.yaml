# Straight-through Gumbel-softmax over M categories per element (biased gradient).
defaults:
  - gumbel_schema
  - _self_
name: gumbel
levels: 16              # M >= 2 categories per element
temperature: 1.0        # tau of the relaxed sample used in the backward pass
