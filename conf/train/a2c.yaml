# On-policy actor-critic with TorchRL's Collector, GAE and A2CLoss (or ClipPPOLoss).
# One update per batch of env.num_envs x steps_per_update env steps.
defaults:
  - a2c_schema
  - _self_
name: a2c
algo: a2c               # a2c | ppo (ClipPPOLoss, ppo_epochs passes over each batch)
env_steps: 2000000      # total env steps (one step of one of the num_envs episodes)
steps_per_update: 8     # rollout length T per env per update
gamma: 0.95             # discount
lmbda: 0.95             # GAE lambda
lr: 2.0e-3              # Adam learning rate (actor and critic)
lr_anneal: false        # decay the learning rate linearly to 0 at env_steps
entropy_coeff: 0.01     # weight of the action-entropy bonus
msg_entropy_coeff: 0.0  # weight of the message-entropy bonus (the sent symbols' entropy, e.g. RCL's bits)
critic_coeff: 1.0       # weight of the value loss (l2)
max_grad_norm: 0.0      # gradient clipping on the global norm (0: off)
normalize_advantage: false  # standardize advantages over the batch
ppo_epochs: 4           # algo=ppo only: passes over each batch
minibatch_size: 0       # env steps per gradient step, shuffled each pass (0: the whole batch, one step a pass)
clip_epsilon: 0.2       # algo=ppo only
eval_every: 51200       # env steps between rows of train.csv (stats of the episodes ended since)
threads: 0              # torch CPU threads (0: torch's default)
checkpoint_every: 25    # save checkpoint.pt (model, critic, optimizer, env and its RNG, collector, RNG)
                        # every N updates (0: never); 25 updates of 2048 steps = one eval_every
