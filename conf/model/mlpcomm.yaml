# Communicating MLP agents for vector observations (dcomm/tasks/vmas/agents.py): per agent an encoder
# (one tanh layer), a message head, the communication component (codec + channel + topology), and an
# action head on [features, received messages]; a centralised critic on all observations.
defaults:
  - mlpcomm_schema
  - _self_
name: mlpcomm
message_size: 10        # message elements n per agent (a channel that imposes its own length overrides it)
hidden: 128             # encoder features and action-head width
critic_hidden: 128      # width of the critic's two hidden layers
share_params: null      # one set of weights for all agents; null: the scenario's (reference: true,
                        # speaker_listener: false)
topology: null          # who hears whom: pairs | all | ring (i hears i-1, i+1) | knearest (with k; VMAS envs, by
                        # the agents' positions each step) | graph (with edges); null: the scenario's (reference:
                        # pairs; speaker_listener: graph, the speaker 0 to the listener 1; team_reference: ring;
                        # any other env: all)
edges: null             # topology=graph: [[sender, receiver], ...]
k: null                 # topology=knearest: each agent hears the k others nearest to it (1..agents-1)
receiver: slots         # how an agent reads what it hears (dcomm/rl/receivers.py): slots (one per sender, side by
                        # side) | mean | attention (pooled over any number of senders, order-free)
# The transceiver of bounded channels (dcomm/channels/transceiver.py): z = sigmoid(sender_gain * head) for unit-input channels
# (gumbel/bernoulli take raw logits); receiver input = receiver_gain * (received - receiver_offset).
sender_gain: 1.0
receiver_gain: 4.0
receiver_offset: 0.5
