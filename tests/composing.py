"""Composing ``dcomm``'s config as the command line does, for tests and their helper modules
(``tests/`` is on ``sys.path``; the ``compose`` fixtures of ``conftest.py`` use it)."""

from __future__ import annotations


def compose_config(*overrides: str, hydra: bool = False):
    """The config ``dcomm`` composes for ``overrides`` (Hydra's own node too with ``hydra=True``)."""
    from hydra import compose, initialize_config_dir

    from dcomm.config import CONF_DIR, register_schemas

    register_schemas()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides), return_hydra_config=hydra)
