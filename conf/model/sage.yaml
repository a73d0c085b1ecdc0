# Two-layer GraphSAGE (mean; Hamilton et al. 2017) whose neighbour messages cross the channel. The
# message is each sender's projected feature relu(W_p x_j + c) (SAGEConv with project=True), of
# message_size elements; the receiver averages what it got, applies lin_l, and adds lin_r of its own
# features (read locally, not sent). See docs/design.md, "GCN and GraphSAGE: what crosses the channel".
defaults:
  - sage_schema
  - _self_
name: sage
hidden: 16              # layer 1 output width (layer 2: classes)
message_size: 16        # elements per link in both layers (the projection's width); null: the layer's
                        # input width, as PyG's SAGEConv(project=True) (on Cora's first layer, 1433)
dropout: 0.5            # on inputs and hidden features
dither: edge            # edge: each edge its own link and dither | node: one message per sender
# Sender/receiver codec of bounded channels (discrete, gumbel), as for model=gat; the real channel
# ignores it (dcomm/channels/transceiver.py):  z = sigmoid(sender_gain * p + bias_gain * b),
#                    receiver value = receiver_gain * (zhat - receiver_offset).
sender_gain: 10.0
bias_gain: 20.0
bias_init: 0.0          # initial sender bias (in units of pre-activation)
receiver_gain: 1.0
receiver_offset: 0.0    # 0: the free symbol (k = 0, no payload bits) is a silent element
prior: factorized       # the entropy coder's prior: factorized | dithered (side needs self-loops: not here)
prior_decay: 0.9        # the prior's update: p <- decay * p + (1 - decay) * this epoch's statistics
rate_prior: null        # the prior loss.rate trains against, if not the coder's
