"""What every multi-agent RL task shares: the tensordict keys (:mod:`dcomm.rl.keys`), the
communication component (:mod:`dcomm.rl.comm`), the pieces every communicating policy shares
(:mod:`dcomm.rl.policy`) and the on-policy A2C/PPO trainer with its config (:mod:`dcomm.rl.onpolicy`).
No task lives here: the grid world is :mod:`dcomm.tasks.gridnav`."""
