# Your own multi-agent env by import path (README, "Extending"; examples/factory_env): factory names a
# callable factory(num_envs=, seed=, **kwargs) that returns a TorchRL EnvBase batched (num_envs,) with one
# or more agent groups (discrete actions, an observation per agent). Its own communication, if any, is
# yours to switch off: dcomm's channel should be the only path between agents.
defaults:
  - factory_schema
  - _self_
name: factory
factory: null           # package.module:function (its folder on PYTHONPATH), e.g. factory_env.envs:make_env
num_envs: 8             # the env's batch size
max_steps: 100          # episodes are cut here (the env may end them sooner)
kwargs: {}              # passed on to the factory
comm: false             # always false: dcomm cannot switch a user env's own communication
