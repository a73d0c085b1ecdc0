# A PettingZoo parallel env through TorchRL's PettingZooEnv (dcomm/tasks/vmas/envs.py), num_envs copies
# side by side; every agent of all its groups in one group "agents" (observations zero-padded to the widest,
# agent i's action taken modulo its own count, dcomm/tasks/vmas/team.py). In the MPE family (mpe2) every
# agent is silenced unless comm=true: its say action is ignored and what others hear of it is zeros.
defaults:
  - pettingzoo_schema
  - _self_
name: pettingzoo
scenario: simple_reference_v3  # an mpe2 env by name (simple_reference_v3, simple_speaker_listener_v4,
                               # simple_world_comm_v3, ...) or a module path with a parallel_env (pkg.module)
num_envs: 8             # copies of the env, stepped one after another (TorchRL's SerialEnv)
max_steps: 25           # episodes are cut here (MPE's max_cycles is set to it; MPE's default is 25)
comm: false             # true: the MPE env's own say actions, heard as MPE has them (a reference arm, channel=none)
kwargs: {}              # the env's own arguments, e.g. env.kwargs.local_ratio=0.5
