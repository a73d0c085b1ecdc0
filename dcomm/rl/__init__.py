"""What every multi-agent RL task shares: the tensordict keys (:mod:`dcomm.rl.keys`), the
communication component (:mod:`dcomm.rl.comm`) with who hears whom (:mod:`dcomm.rl.topology`) and how a
receiver reads it (:mod:`dcomm.rl.receivers`), the pieces every communicating policy shares
(:mod:`dcomm.rl.policy`), the bits of the messages (:mod:`dcomm.rl.message_bits`) and the on-policy A2C/PPO
trainer with its config (:mod:`dcomm.rl.onpolicy`).
No task lives here: the grid world is :mod:`dcomm.tasks.gridnav`."""
