"""One source of defaults: every component is built from its YAML, its constructor has no defaults of its own,
takes exactly the YAML's keys (plus what it ``requires`` from the system) and uses every one; unknown keys and
values out of range are refused when a component is built, not only when a config is composed."""

from __future__ import annotations

import ast
import inspect
import textwrap

import components
import pytest
from omegaconf import OmegaConf

import osdbench.filters  # noqa: F401
import osdbench.simulators  # noqa: F401
from osdbench.method.model import OSDNet
from osdbench.method.system import OSDSystem
from osdbench.plumbing.config import ConfigError, compose, group_options
from osdbench.plumbing.registry import DYNAMICS, FILTERS, ComponentError
from osdbench.simulators.contacts import ContactModel
from osdbench.simulators.force_laws import ForceLaw, TorqueLaw
from osdbench.simulators.integration import SubstepIntegrator
from osdbench.simulators.pd_gains import PDGains
from osdbench.simulators.priors import RigidBodyPriors

#: what a system provides to the components that ask (``requires``)
PROVIDED = {"feature_dim": 40, "embedding_dim": 16, "gru_size": 8, "reads_mass_matrix": False,
            "character_inertia": "authors", "character_urdf": None, "character_frame": "ours"}
PARTS = [PDGains, ContactModel, SubstepIntegrator, RigidBodyPriors, ForceLaw, TorqueLaw, OSDNet, OSDSystem]


def _classes():
    return ([FILTERS.get(n) for n in FILTERS.names()] + [DYNAMICS.get(n) for n in DYNAMICS.names()] + PARTS)


@pytest.mark.parametrize("group, registry", [("filter", FILTERS), ("dynamics", DYNAMICS)])
def test_every_yaml_builds_its_component(group, registry):
    options = group_options(group)
    assert set(options) == set(registry.names()), "a YAML without a component or a component without a YAML"
    for option in options:
        registry.build(components.section(group, option), provided=PROVIDED)


@pytest.mark.parametrize("cls", _classes(), ids=lambda c: c.__name__)
def test_constructors_have_no_defaults_of_their_own(cls):
    params = [p for n, p in inspect.signature(cls.__init__).parameters.items() if n != "self"]
    with_default = [p.name for p in params if p.default is not p.empty]
    assert not with_default, f"{cls.__name__}.__init__ defaults {with_default}: the YAML is the one source"
    assert not any(p.kind is p.VAR_KEYWORD for p in params), f"{cls.__name__} swallows unknown keys (**kwargs)"


@pytest.mark.parametrize("cls", _classes(), ids=lambda c: c.__name__)
def test_constructors_use_every_key_they_take(cls):
    """A key a constructor takes but never reads is a dead key (``online`` was one)."""
    if "__init__" not in cls.__dict__:
        return  # inherits its parent's, checked there
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls.__init__)))
    fn = tree.body[0]
    names = {n.id for n in ast.walk(fn) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Load)}
    unused = [a.arg for a in fn.args.args[1:] + fn.args.kwonlyargs if a.arg not in names]
    assert not unused, f"{cls.__name__}.__init__ never reads {unused}"


def test_an_unknown_key_is_refused_naming_it():
    with pytest.raises(ComponentError, match="unknown key.*online.*configs/filter/median.yaml"):
        FILTERS.build({"name": "median", "kernel": 5, "online": True})
    with pytest.raises(ComponentError, match="missing key.*kernel"):
        FILTERS.build({"name": "median"})
    with pytest.raises(ConfigError, match="filter.online"):
        compose(["filter=kalmannet", "filter.online=true"])  # the dead key is gone from the YAMLs too


def test_build_applies_the_schema_of_its_section():
    with pytest.raises(ComponentError, match="filter.kernel.*odd"):
        FILTERS.build({"name": "median", "kernel": 4})
    with pytest.raises(ComponentError, match="filter.order.*below filter.window"):
        FILTERS.build({"name": "savgol", "window": 5, "order": 5})
    bad = components.section("dynamics", "pd")
    bad["integration"]["substep_error"] = "sometimes"
    with pytest.raises(ComponentError, match="dynamics.integration.substep_error"):
        DYNAMICS.build(bad, provided=PROVIDED)


def test_a_required_value_comes_from_the_system():
    with pytest.raises(ComponentError, match="needs 'feature_dim'"):
        FILTERS.build(components.section("filter", "kalmannet"))


class _Reads(dict):
    """A config section that records which keys were read (nested sections too)."""

    def __init__(self, data, seen, prefix=""):
        super().__init__({k: _Reads(v, seen, f"{prefix}{k}.") if isinstance(v, dict) else v for k, v in data.items()})
        self.seen, self.prefix = seen, prefix

    def __getitem__(self, k):
        self.seen.add(self.prefix + k)
        return super().__getitem__(k)

    def get(self, k, default=None):
        self.seen.add(self.prefix + k)
        return super().get(k, default)


def _leaves(d, prefix=""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _leaves(v, f"{prefix}{k}.")
        else:
            yield prefix + k


def test_the_system_reads_every_key_of_the_model_section():
    """``model`` is read by the system itself: every key of configs/model/osdnet.yaml is used by a row that
    fuses or one that tracks, with the authors' heads or ours (``name`` names the group's option)."""
    seen = set()
    for filt, heads in (("kalmannet", "authors"), ("none", "authors"), ("kalmannet", "ours"), ("none", "ours")):
        cfg = compose(["profile=smoke", f"filter={filt}", "dynamics=pd_inertia_bias", f"model.heads={heads}"])
        model = OmegaConf.to_container(cfg.model, resolve=True)
        OSDSystem(filter=OmegaConf.to_container(cfg.filter), dynamics=OmegaConf.to_container(cfg.dynamics),
                  model=_Reads(model, seen), fps=25.0, character_inertia="authors", compile=False,
                  character_urdf=None, character_frame="authors")
    unread = sorted(set(_leaves(model)) - seen - {"name"})
    assert not unread, f"model keys no code reads: {unread}"


def test_the_read_tracker_sees_an_unread_key():
    seen = set()
    r = _Reads({"a": 1, "b": {"c": 2}}, seen)
    r["a"]
    assert set(_leaves({"a": 1, "b": {"c": 2}})) - seen == {"b.c"}
