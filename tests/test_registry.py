"""Registries (``dcomm.registry``): every option of every group composes from its YAML into its validated
dataclass, dataclass defaults agree with the YAML, a taken name cannot be registered twice, plugins
are imported from ``DCOMM_PLUGINS`` (and entry points), a plugin's YAML folder becomes selectable."""

from __future__ import annotations

import dataclasses
import functools
import sys
from dataclasses import dataclass
from types import SimpleNamespace

import pytest
from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

import dcomm.registry as registry_module
from composing import compose_config
from dcomm.channels import DiscreteChannel, DiscreteChannelConfig
from dcomm.config import CONF_DIR, register_schemas, to_objects
from dcomm.registry import (CHANNELS, CONFIG_DIRS, LOGGERS, PLUGINS_ENV, REGISTRIES, TASKS, Registry, add_config_dir,
                            load_plugins, register_config, registry)

load_plugins()
OPTIONS = [(group, name) for group, reg in REGISTRIES.items() for name in reg.names()]


def _has_defaults(config: type) -> bool:
    return all(f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
               for f in dataclasses.fields(config))


def test_the_builtin_groups_and_options():
    builtin = {g: sorted(n for n in reg.names() if (CONF_DIR / g / f"{n}.yaml").is_file())
               for g, reg in REGISTRIES.items()}
    builtin = {g: names for g, names in builtin.items() if names}  # a plugin's own group has no YAML here
    assert builtin == {"channel": ["bernoulli", "discrete", "gumbel", "none", "real"], "task": ["cora", "gridnav", "vmas"],
                       "logger": ["csv", "tensorboard", "wandb"], "loss": ["length"], "train": ["a2c", "cora"],
                       "model": ["ffcomm", "gat", "gcn", "mlpcomm", "sage"], "env": ["factory", "gridnav", "pettingzoo", "vmas"],
                       "faults": ["bsc", "freed", "none"], "teacher": ["real"]}
    assert (CHANNELS, TASKS, LOGGERS) == (registry("channel"), registry("task"), registry("logger"))
    assert all(CHANNELS[n].cls is not None for n in CHANNELS) and all(TASKS[n].cls is not None for n in TASKS)


# the task an option (or every option of a group) needs beside the default one (cora, which trains graph models)
CONTEXT = {"faults": ("task=gridnav",), "model=ffcomm": ("task=gridnav",), "model=mlpcomm": ("task=vmas",),
           "env=pettingzoo": ("task=vmas",)}  # env=factory composes under cora: task=vmas needs its env.factory


def _context(group: str, name: str) -> tuple[str, ...]:
    return CONTEXT.get(f"{group}={name}", CONTEXT.get(group, ()))


@functools.cache
def _composed(group: str, name: str):
    """The config composed for ``group=name`` (read only by both tests below: composed once for the two)."""
    return compose_config(f"{group}={name}", *_context(group, name))


@pytest.mark.parametrize("group, name", OPTIONS, ids=[f"{g}={n}" for g, n in OPTIONS])
def test_each_option_composes_from_its_yaml_into_its_dataclass(group, name):
    entry = REGISTRIES[group][name]
    yaml = CONF_DIR / group / f"{name}.yaml"
    assert yaml.is_file() or _has_defaults(entry.config), f"{group}/{name}: no YAML and no defaults to stand for it"
    objs = to_objects(_composed(group, name))  # builds every group's dataclass: its checks ran on the YAML's values
    obj = objs[group]
    assert type(obj) is entry.config and obj.name == name
    if not yaml.is_file():
        return
    raw = OmegaConf.to_container(OmegaConf.load(yaml))
    assert any(f"{name}_schema" in str(d) for d in raw.pop("defaults"))  # the YAML pulls its schema
    if isinstance(raw.get(group), dict):  # a `# @package _global_` option (task=gridnav) nests its own group
        raw = raw[group]
    values = dataclasses.asdict(obj)
    for key, value in raw.items():
        assert values[key] == value, f"{group}/{name}.yaml: {key}"


def _plain(value):
    return dataclasses.asdict(value) if dataclasses.is_dataclass(value) else value


@pytest.mark.parametrize("group, name", OPTIONS, ids=[f"{g}={n}" for g, n in OPTIONS])
def test_dataclass_defaults_equal_the_yaml_values(group, name):
    """A default in a config dataclass (all of a channel's, a few of the others') must be what the
    YAML says too: code that builds the dataclass without the YAML gets the same run."""
    config = REGISTRIES[group][name].config
    defaults = {f.name: f.default for f in dataclasses.fields(config) if f.default is not dataclasses.MISSING}
    defaults.update({f.name: _plain(f.default_factory()) for f in dataclasses.fields(config)
                     if f.default_factory is not dataclasses.MISSING})
    obj = to_objects(_composed(group, name))[group]
    composed = dataclasses.asdict(obj)
    assert {k: composed[k] for k in defaults} == defaults
    if _has_defaults(config):
        assert config() == obj


# -- registering -----------------------------------------------------------------------------------
def test_a_taken_name_cannot_be_registered_again():
    class Other(DiscreteChannel):
        pass

    with pytest.raises(ValueError, match=r"^channel 'discrete' is registered already "
                                         r"\(by dcomm.channels.discrete.DiscreteChannel\)$"):
        CHANNELS.register("discrete", DiscreteChannelConfig)(Other)
    assert CHANNELS["discrete"].cls is DiscreteChannel and Other.registry_name == "discrete"  # inherited only
    assert "registry_name" not in Other.__dict__

    @dataclass
    class OtherLoss:
        name: str = "length"

    with pytest.raises(ValueError, match=r"^loss 'length' is registered already \(by dcomm.losses.LengthLossConfig\)$"):
        register_config("loss", "length")(OtherLoss)
    # the same pair again (a module imported twice) is no error and changes nothing
    CHANNELS.register("discrete", DiscreteChannelConfig)(DiscreteChannel)
    assert CHANNELS["discrete"].cls is DiscreteChannel


def test_a_registry_by_name():
    reg: Registry = Registry("widget")

    @dataclass
    class WidgetConfig:
        name: str = "w"
        size: int = 2

    class Widget:
        def __init__(self, size):
            self.size = size

        @classmethod
        def from_config(cls, cfg, extra=0):
            return cls(cfg.size + extra)

    reg.register("w", WidgetConfig)(Widget)
    assert Widget.registry_name == "w" and "w" in reg and list(reg) == ["w"] == reg.names()
    assert reg.build(WidgetConfig(size=5), extra=1).size == 6
    with pytest.raises(ValueError, match=r"^widget.name must be one of w; got 'v'$"):
        reg.build(WidgetConfig(name="v"))
    reg.add("c", None, WidgetConfig)
    with pytest.raises(ValueError, match="widget 'c' is a config, not a component"):
        reg.build(WidgetConfig(name="c"))


# -- plugins ------------------------------------------------------------------------------------------
@pytest.fixture
def plugin(tmp_path, monkeypatch):
    """``plugin(name, source)``: a module on sys.path for this test only (unloaded after it)."""
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(registry_module, "_loaded", set(registry_module._loaded))
    names = []

    def write(name: str, source: str) -> str:
        (tmp_path / f"{name}.py").write_text(source)
        names.append(name)
        return name

    yield write
    for name in names:
        sys.modules.pop(name, None)


def test_load_plugins_imports_the_modules_named_in_the_environment(plugin, monkeypatch):
    a = plugin("dcomm_test_plugin_a", "import sys\nsys.dcomm_test_imports = getattr(sys, 'dcomm_test_imports', 0) + 1\n")
    b = plugin("dcomm_test_plugin_b", "LOADED = True\n")
    monkeypatch.setattr(sys, "dcomm_test_imports", 0, raising=False)
    monkeypatch.setenv(PLUGINS_ENV, f" {a}, {b} ,")
    names = load_plugins()
    n = len(registry_module.BUILTIN)
    assert names[:n] == list(registry_module.BUILTIN) and names[n:n + 2] == [a, b]  # then the entry points
    assert sys.modules[b].LOADED and sys.dcomm_test_imports == 1
    load_plugins()  # once per process
    assert sys.dcomm_test_imports == 1


def test_load_plugins_imports_entry_points(plugin, monkeypatch):
    name = plugin("dcomm_test_plugin_ep", "LOADED = True\n")
    monkeypatch.delenv(PLUGINS_ENV, raising=False)
    seen = []

    def entry_points(group):
        seen.append(group)
        return [SimpleNamespace(value=name)]

    monkeypatch.setattr(registry_module.metadata, "entry_points", entry_points)
    assert load_plugins()[-1] == name and sys.modules[name].LOADED and seen == ["dcomm.plugins"]


def test_a_missing_plugin_is_an_import_error_naming_it(plugin, monkeypatch):
    monkeypatch.setenv(PLUGINS_ENV, "dcomm_no_such_plugin_here")
    with pytest.raises(ImportError, match=r"^dcomm plugin 'dcomm_no_such_plugin_here' \(DCOMM_PLUGINS or entry point\): "
                                          r"No module named 'dcomm_no_such_plugin_here'$"):
        load_plugins()
    broken = plugin("dcomm_test_plugin_broken", "import dcomm_not_installed_either\n")
    monkeypatch.setenv(PLUGINS_ENV, broken)
    with pytest.raises(ImportError, match=f"dcomm plugin '{broken}'.*dcomm_not_installed_either"):
        load_plugins()


@pytest.fixture
def scratch_group():
    """A config group that exists for one test only (removed from the registries and the ConfigStore)."""
    yield "dcomm_test_group"
    REGISTRIES.pop("dcomm_test_group", None)
    ConfigStore.instance().repo.pop("dcomm_test_group", None)
    for path in list(CONFIG_DIRS):
        if "dcomm_test_conf" in str(path):
            CONFIG_DIRS.remove(path)


def test_a_plugin_option_with_defaults_needs_no_yaml(plugin, monkeypatch, compose_cfg, scratch_group):
    name = plugin("dcomm_test_plugin_opt", f'''
from dataclasses import dataclass
from dcomm.registry import register_config

@register_config("{scratch_group}", "opt")
@dataclass
class OptConfig:
    name: str = "opt"
    size: int = 3

    def __post_init__(self):
        if self.size < 1:
            raise ValueError(f"{scratch_group}.size must be >= 1, got {{self.size}}")
''')
    monkeypatch.setenv(PLUGINS_ENV, name)
    register_schemas()
    objs = to_objects(compose_cfg(f"+{scratch_group}=opt", f"{scratch_group}.size=5"))
    assert type(objs[scratch_group]).__name__ == "OptConfig" and objs[scratch_group].size == 5
    from dcomm.config import ConfigError

    with pytest.raises(ConfigError, match=f"{scratch_group}.size must be >= 1, got 0"):
        to_objects(compose_cfg(f"+{scratch_group}=opt", f"{scratch_group}.size=0"))


def test_add_config_dir_makes_a_plugins_yaml_selectable(tmp_path, compose_cfg, scratch_group):
    with pytest.raises(ValueError, match="does not exist"):
        add_config_dir(tmp_path / "nowhere")
    conf = tmp_path / "dcomm_test_conf"
    (conf / scratch_group).mkdir(parents=True)
    (conf / scratch_group / "small.yaml").write_text("# @package _global_\ncustom_key: 7\n")
    (conf / scratch_group / "local.yaml").write_text("name: local\nwidth: 2\n")
    add_config_dir(conf)
    add_config_dir(conf)  # once
    assert CONFIG_DIRS.count(conf.resolve()) == 1
    register_schemas()
    assert compose_cfg(f"+{scratch_group}=small").custom_key == 7  # its @package header is honoured
    assert compose_cfg(f"+{scratch_group}=local")[scratch_group] == {"name": "local", "width": 2}
