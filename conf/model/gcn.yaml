# Two-layer GCN (Kipf and Welling 2017) whose neighbour messages cross the channel: each sender's
# projection (lin(x_j)) is the message; the receiver weighs what it got by the normalised edge weight.
defaults:
  - gcn_schema
  - _self_
name: gcn
hidden: 16              # layer 1 width: its message has hidden elements per link (layer 2: classes)
dropout: 0.5            # on inputs and hidden features
dither: edge            # edge: each edge its own link and dither | node: one message per sender
# Sender/receiver codec of bounded channels (discrete, gumbel), as for model=gat; the real channel
# ignores it (dcomm/channels/transceiver.py):  z = sigmoid(sender_gain * x + bias_gain * b),
#                    receiver value = receiver_gain * (zhat - receiver_offset).
sender_gain: 10.0
bias_gain: 20.0
bias_init: 0.0          # initial sender bias (in units of pre-activation)
receiver_gain: 1.0
receiver_offset: 0.0    # 0: the free symbol (k = 0, no payload bits) is a silent element
prior: factorized       # the entropy coder's prior: factorized | dithered | side (as for model=gat)
prior_decay: 0.9        # the prior's update: p <- decay * p + (1 - decay) * this epoch's statistics
prior_contexts: 8       # side prior: buckets of the receiver's own z in [0, 1]
rate_prior: null        # the prior loss.rate trains against, if not the coder's
