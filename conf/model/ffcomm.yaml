# Feed-forward communicating policy, parameters shared by both robots. Actor: conv stack + fully
# connected encoder of the (2, G, G) observation -> features and a message; the message crosses
# the channel to the OTHER robot; an action head maps [own features, received message] to 5
# action logits. Critic: a separate conv stack + 2 fully connected layers on the full state.
defaults:
  - ffcomm_schema
  - _self_
name: ffcomm
message_size: 10        # message elements n (the sender emits channel.input_size(n) outputs);
                        # a channel that imposes its own length (RCL: channel.bits) overrides it
conv1: 16               # channels of the first 3x3 conv
conv2: 32               # channels of the second 3x3 conv
hidden: 128             # encoder features and action-head width
critic_hidden: 128      # critic's hidden fully connected layer
message_from: observation  # what the sender head reads: observation (the shared encoder of both planes,
                        # as in the thesis) | goal (its own conv + fully connected encoder of the other
                        # robot's goal plane only: the message cannot depend on the sender's cell, so a
                        # memoryless code needs fewer wire bits)
# The transceiver of bounded channels (discrete, gumbel, bernoulli); real and none ignore it (dcomm/channels/transceiver.py):
#   z = sigmoid(sender_gain * sender head) (unit-input channels; gumbel/bernoulli take raw logits),
#   action-head input = receiver_gain * (received value - receiver_offset).
sender_gain: 1.0
receiver_gain: 4.0      # 4 = 1 / sigmoid'(0): near z = 1/2 the receiver sees the raw head's scale
receiver_offset: 0.5    # centres values in [0, 1]
