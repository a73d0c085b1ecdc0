# A VMAS scenario in dcomm's version (dcomm/tasks/vmas/scenarios.py): every environment draws its own
# goals at each reset, and the agents are silent (the env's own communication is off), so a private
# observation reaches another agent only through the dcomm channel. Discrete actions (9 moves).
defaults:
  - vmas_schema
  - _self_
name: vmas
scenario: simple_reference  # simple_reference: two agents, each knows only the OTHER's goal landmark |
                            # simple_speaker_listener: an immovable speaker sees the goal, a listener moves
num_envs: 256           # parallel environments batched inside one VMAS env
max_steps: 100          # every episode lasts this many steps (the scenarios never end early; BenchMARL uses 100)
comm: 0                 # the env's own communication (a reference arm, with channel=none): 0 off, or C >= 2
                        # symbols, one discrete comm action per step (log2 C bits) heard by the partner
