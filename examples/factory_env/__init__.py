"""A multi-agent env of your own for dcomm's multi-agent task, outside the package: ``envs.make_env``
builds it.

With this folder's parent on ``PYTHONPATH``, ``dcomm task=vmas env=factory
env.factory=factory_env.envs:make_env`` trains communicating agents on it; ``env.kwargs.symbols=8``
is passed on to ``make_env``. No plugin is needed: dcomm imports the factory by its path.
"""
