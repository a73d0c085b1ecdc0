# Two-layer GAT (Velickovic et al. 2018, Cora set-up) whose neighbour messages cross the channel.
defaults:
  - gat_schema
  - _self_
name: gat
hidden: 8               # message length per head in layer 1 (features per head)
heads: 8                # attention heads in layer 1; its message has heads * hidden elements
out_heads: 1            # heads in layer 2 (classes per head, averaged)
dropout: 0.6            # on inputs, hidden features and attention weights
dither: edge            # edge: each edge its own link and dither | node: one message per sender
# Sender/receiver codec of bounded channels (discrete, gumbel); the real channel ignores it
# (dcomm/channels/transceiver.py):  z = sigmoid(sender_gain * x + bias_gain * b),
#                    receiver value = receiver_gain * (zhat - receiver_offset).
# sender_gain lets the projection spread z over [0, 1] (past the dither) within the epoch budget;
# bias_gain lets the length penalty move the per-element bias b fast enough to shorten messages
# (docs/design.md, "the bias trap").
sender_gain: 10.0
bias_gain: 20.0
bias_init: 0.0          # initial sender bias (in units of pre-activation)
receiver_gain: 1.0
receiver_offset: 0.0    # 0: the free symbol (k = 0, no payload bits) is a silent element, so a short
                        # message is a sparse one; 0.5 centres the received values
prior: factorized       # the entropy coder's prior: factorized (a categorical per element) | dithered (a
                        # density of z per element, coding k given the shared dither; discrete channel only)
                        # | side (dithered, one density per bucket of the receiver's own z for that element)
prior_decay: 0.9        # the prior's update: p <- decay * p + (1 - decay) * this epoch's statistics
prior_contexts: 8       # side prior: buckets of the receiver's own z in [0, 1]
rate_prior: null        # the prior loss.rate trains against, if not the coder's (e.g. dithered under prior=side)
