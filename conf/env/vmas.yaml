# A VMAS scenario. simple_reference and simple_speaker_listener are dcomm's versions
# (dcomm/tasks/vmas/scenarios.py), team_reference dcomm's own (dcomm/tasks/vmas/team_reference.py):
# every environment draws its own goals at each reset, and the agents are silent, so a private observation
# reaches another agent only through the dcomm channel. Any other name is VMAS's own scenario (navigation,
# balance, dispersion, simple_spread, simple_tag, ...), its keyword arguments in kwargs, every agent silenced
# (no communication action; what it would be heard saying is zeros). Discrete actions.
defaults:
  - vmas_schema
  - _self_
name: vmas
scenario: simple_reference  # simple_reference: two agents, each knows only the OTHER's goal landmark |
                            # simple_speaker_listener: an immovable speaker sees the goal, a listener moves |
                            # team_reference: N agents in a ring, each knows only the NEXT one's goal
                            # (env.kwargs: n_agents, landmarks, shared_reward) |
                            # any VMAS scenario by name (an unknown name lists them)
num_envs: 256           # parallel environments batched inside one VMAS env
max_steps: 100          # every episode lasts this many steps (the scenarios never end early; BenchMARL uses 100)
comm: 0                 # the env's own communication (a reference arm, with channel=none). dcomm's scenarios:
                        # 0 off, or C >= 2 symbols, one discrete comm action per step (log2 C bits) heard by the
                        # partner; VMAS's own: false (silenced) or true (the scenario's own dim_c)
kwargs: {}              # VMAS's scenario's own arguments, e.g. env.kwargs.n_agents=4 for navigation
