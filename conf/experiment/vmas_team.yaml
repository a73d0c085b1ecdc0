# @package _global_
# Teams of N agents on dcomm's team_reference (each agent's goal is seen only by the agent before it in the ring):
# N = 2, 4, 8, 16; real-valued messages, discrete M=16 and no messages with the scenario's ring and per-sender
# slots, and M=16 with everyone hearing everyone through attention pooling; 3 seeds. Run: dcomm experiment=vmas_team
defaults:
  - override /task: vmas
  - override /hydra/sweeper: dcomm
  - _self_
env:
  scenario: team_reference
  num_envs: 32                # 32 x 32-step rollouts a PPO update, as in the short runs of docs/design.md
  kwargs:
    shared_reward: false      # each agent's own distance (the team return is the same mean)
model:
  message_size: 10
hydra:
  mode: MULTIRUN
  sweep:
    dir: outputs/sweeps/vmas_team
  sweeper:
    arms:                     # each line is one arm here
      - channel=real                          # 10 32-bit floats from each neighbour in the ring
      - channel=discrete channel.levels=16    # 10 elements x 16 levels
      - channel=none                          # no communication (receivers get zeros)
      - channel=discrete channel.levels=16 model.topology=all model.receiver=attention  # all N-1, pooled
    params:                   # crossed with every arm
      env.kwargs.n_agents: 2,4,8,16
      seed: range(3)
