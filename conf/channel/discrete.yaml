# Dithered quantizer: k = round((z + eps) / d), zhat = k d - eps, d = 1/(M-1), eps ~ U(-d/2, d/2).
defaults:
  - discrete_schema
  - _self_
name: discrete
levels: 16              # M >= 2 message levels per element
dither: shared          # shared: subtractive dither from a shared seed | none: plain rounding
out_of_range: error     # z outside [0, 1]: error | clamp
seed: null              # shared-noise seed; null draws eps from torch's seeded generator
