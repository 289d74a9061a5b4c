"""Contract test over every registry entry (issue 14.1), as scikit-fem loops one property over
every element: each entry builds, validates its input, returns its documented type, and its name
is offered by every CLI flag and config field that chooses one of its kind.

The registry is the single source: ``gearctl.stiffness.MODELS`` and
``gearctl.sim.controllers.CONTROLLERS`` are live views of it, the CLI and the config read it. The
lists in MODULE_LISTS that are still literals in their owners' modules are kept equal to it by
this test (docs/developing.md lists them). A deliberate subset is listed with its reason in
SUBSETS. ``test_a_new_stiffness_model_needs_its_module_and_one_registration`` adds a throw-away
model the way docs/developing.md says and checks where it shows up.
"""

from __future__ import annotations

import argparse
import dataclasses

import pytest

import gearctl
from gearctl import config, registry
from gearctl.cli import build_parser
from gearctl.errors import InputError, ModelNotApplicable

#: (registry key, command, flag) of every CLI choice list that must offer all entries.
CLI_FLAGS = [
    ("stiffness", "stiffness", "--model"),
    ("stiffness", "derive", "--stiffness"),
    ("stiffness", "simulate", "--plant-model"),
    ("stiffness", "simulate", "--controller-model"),
    ("stiffness", "stability", "--plant-model"),
    ("stiffness", "stability", "--controller-model"),
    ("stiffness", "margins", "--plant-model"),
    ("plant", "simulate", "--plant"),
    ("plant", "simulate", "--controller-dof"),
    ("plant", "derive", "--model"),
    ("law", "simulate", "--controller"),
    ("law", "stability", "--controller"),
    ("law", "margins", "--controller"),
    ("load_case", "simulate", "--case"),
]
#: (registry key, config section class, field) of every schema field choosing an entry.
CONFIG_FIELDS = [
    ("stiffness", config.StiffnessConfig, "models"),
    ("law", config.ControllerConfig, "laws"),
    ("plant", config.SimulationConfig, "plant"),
    ("load_case", config.SimulationConfig, "cases"),
]
#: Module-level lists that must equal the registry.
MODULE_LISTS = [
    ("stiffness", "gearctl.stiffness", "MODELS"),
    ("stiffness", "gearctl.config", "STIFFNESS_MODELS"),
    ("stiffness", "gearctl.run.verdict", "PLANT_MODELS"),
    ("stiffness", "gearctl.stiffness.helical", "HELICAL_MODELS"),
    ("stiffness", "gearctl.cli.cmd_stiffness", "MODEL_CHOICES"),
    ("plant", "gearctl.sim.cases", "PLANTS"),
    ("law", "gearctl.sim.controllers", "CONTROLLERS"),
    ("law", "gearctl.config", "CONTROLLERS"),
]
#: Deliberate subsets: (registry key, where) -> reason.
SUBSETS = {
    ("stiffness", "config.StiffnessConfig.plant"): "the config's plant stiffness excludes iso6336 "
    "(gearctl.config.PLANT_MODELS; the CLI's --plant-model does not: see docs/developing.md)",
}

ENTRIES = [(key, e.name) for key, reg in registry.REGISTRIES.items() for e in reg]


@pytest.fixture(scope="module")
def pair():
    return gearctl.default_pair()


@pytest.fixture(scope="module")
def parser_actions():
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    out = {}
    for cmd, sp in sub.choices.items():
        for action in sp._actions:
            for opt in action.option_strings:
                out[(cmd, opt)] = action
    return out, {cmd: sp.format_help() for cmd, sp in sub.choices.items()}


def _supported_pair():
    """The default pair with its gear held on a 40 mm hub: inside Sainsot's 1.4 <= h_f <= 7."""
    p = gearctl.default_pair()
    return type(p)(p.pinion, dataclasses.replace(p.gear, support_diameter=40e-3))


def _build(key, name, pair):
    reg = registry.REGISTRIES[key]
    if key == "stiffness":
        if name == "energy-foundation":
            # outside its domain on the default pair (h_f = 8.7): documented ModelNotApplicable
            with pytest.raises(ModelNotApplicable):
                reg.build(name, pair)
            pair = _supported_pair()
        return reg.build(name, pair)
    if key == "plant":
        return reg.build(name, pair, 2.0e8)
    if key == "law":
        return reg.build(name, pair, registry.STIFFNESS_MODELS.build("fe", pair))
    return reg.build(name, duration=1.0, seed=3)


def _bad_call(key, name, pair):
    reg = registry.REGISTRIES[key]
    if key == "stiffness":
        return lambda: reg.build(name, "not a pair")
    if key == "plant":
        return lambda: reg.build(name, pair, -1.0)  # a negative mesh stiffness
    if key == "law":
        return lambda: reg.build(name, pair, registry.STIFFNESS_MODELS.build("fe", pair),
                                 gains=(1.0,) * 7)
    return lambda: reg.build(name, duration=-1.0)


@pytest.mark.filterwarnings("ignore::gearctl.stiffness.FitDomainWarning")
@pytest.mark.parametrize("key, name", ENTRIES)
def test_entry_builds_and_returns_its_documented_type(key, name, pair):
    entry = registry.REGISTRIES[key].get(name)
    obj = _build(key, name, pair)
    assert isinstance(obj, entry.type()), (key, name, type(obj))
    if key == "stiffness":
        assert obj.model == name
    if key == "plant":
        assert obj.metadata["model"] == name


@pytest.mark.parametrize("key, name", ENTRIES)
def test_entry_validates_its_input(key, name, pair):
    with pytest.raises(InputError):
        _bad_call(key, name, pair)()


@pytest.mark.parametrize("key, name", ENTRIES)
def test_entry_is_offered_by_the_cli_and_in_help(key, name, parser_actions):
    actions, helps = parser_actions
    flags = [(c, f) for k, c, f in CLI_FLAGS if k == key]
    assert flags, f"no CLI flag chooses a {key}"
    for cmd, flag in flags:
        action = actions[(cmd, flag)]
        choices = [str(c) for c in action.choices]
        assert name in choices, f"gearctl {cmd} {flag} does not offer {name!r} ({choices})"
        assert flag in helps[cmd]


@pytest.mark.parametrize("key, name", ENTRIES)
def test_entry_is_in_the_config_schema(key, name):
    fields = [(cls, f) for k, cls, f in CONFIG_FIELDS if k == key]
    assert fields
    for cls, fname in fields:
        meta = {f.name: f.metadata for f in dataclasses.fields(cls)}[fname]
        assert name in [str(c) for c in meta["choices"]], (cls.__name__, fname)


@pytest.mark.parametrize("key, module, attr", MODULE_LISTS)
def test_module_lists_equal_their_registry(key, module, attr):
    import importlib

    values = tuple(str(v) for v in getattr(importlib.import_module(module), attr))
    assert values == registry.REGISTRIES[key].names(), f"{module}.{attr}"


def test_known_subsets_are_subsets():
    assert set(config.PLANT_MODELS) < set(registry.STIFFNESS_MODELS.names())
    assert "iso6336" not in config.PLANT_MODELS, SUBSETS


def test_registry_api_errors_and_docs():
    reg = registry.Registry("widget")
    reg.register("a", "gearctl.sim.loads:registry_case", "the a", "gearctl.sim.loads:Load", case=1)
    with pytest.raises(InputError, match="already registered"):
        reg.register("a", "x:y", "again", "x:Y")
    with pytest.raises(InputError, match=r"unknown widget 'b'.*\['a'\]"):
        reg.get("b")
    with pytest.raises(InputError, match="module:attribute"):
        reg.register("c", "nocolon", "bad", "x:Y")
    assert "| `a` | the a | `Load` |" in reg.table()
    assert reg.names() == ("a",) and "a" in reg and len(reg) == 1
    for r in registry.REGISTRIES.values():
        assert all(e.description for e in r)

    assert reg.build("a", duration=1.0).nominal == pytest.approx(20.0)
    view = reg.live_names()
    reg.register("d", "gearctl.sim.loads:registry_case", "the d", "gearctl.sim.loads:Load", case=2)
    assert view == ("a", "d") and "d" in view and len(view) == 2 and view[-1] == "d"
    assert reg.unregister("d").name == "d" and view == ("a",)
    with pytest.raises(InputError, match="unknown widget 'd'"):
        reg.unregister("d")


def test_lower_layer_lists_are_live_views_of_the_registry(pair):
    """A law or stiffness model registered at run time is at once in the lists of the layers
    below the CLI (they are views, not copies)."""
    from gearctl.sim.controllers import CONTROLLERS
    from gearctl.stiffness import MODELS, mesh_stiffness

    registry.STIFFNESS_MODELS.register("test-const", "gearctl.stiffness.iso6336:iso_mesh_stiffness",
                                       "test only", "gearctl.stiffness.result:MeshStiffness")
    registry.LAWS.register("test-law", "gearctl.sim.controllers:registry_law", "test only",
                           "gearctl.sim.closed_loop:Controller", kind="baseline")
    try:
        assert "test-const" in MODELS and MODELS[-1] == "test-const"
        assert "test-law" in CONTROLLERS
        k = mesh_stiffness(pair, "test-const")  # dispatched through its registry factory
        assert k.mean == pytest.approx(mesh_stiffness(pair, "iso6336").mean, rel=1e-12)
    finally:
        registry.STIFFNESS_MODELS.unregister("test-const")
        registry.LAWS.unregister("test-law")
    assert "test-const" not in MODELS and MODELS == registry.STIFFNESS_MODELS.names()


_NEW_MODEL = '''
import numpy as np
from gearctl.errors import InputError
from gearctl.stiffness.energy import uniform_grid
from gearctl.stiffness.result import MeshStiffness


def constant(pair, n_points=None, stiffness=7.5e8, **opts):
    """A throw-away model: a constant mesh stiffness [N/m]."""
    if not hasattr(pair, "mesh_period"):
        raise InputError(f"'pair' must be a GearPair (got {type(pair).__name__})")
    theta = uniform_grid(pair.mesh_period, n_points or 100)
    return MeshStiffness(pair=pair, model="tmp-constant", theta=theta,
                         k=np.full(theta.shape, float(stiffness)), period=pair.mesh_period)
'''

_PROBE = '''
import json, sys
sys.path.insert(0, sys.argv[1])
from gearctl import registry
# what one line in gearctl/registry.py does (it runs before anything reads the registry)
registry.STIFFNESS_MODELS.register("tmp-constant", "tmp_model:constant", "a throw-away constant",
                                   "gearctl.stiffness.result:MeshStiffness")
import argparse, dataclasses
from gearctl import config
from gearctl.cli import build_parser, main
import gearctl.stiffness
parser = build_parser()
sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
flags = {f"{cmd} {opt}": "tmp-constant" in [str(c) for c in (act.choices or ())]
         for cmd, sp in sub.choices.items() for act in sp._actions for opt in act.option_strings
         if act.choices and "energy" in [str(c) for c in act.choices]}
meta = {f.name: f.metadata for f in dataclasses.fields(config.StiffnessConfig)}
out = {"flags": flags, "config_models": "tmp-constant" in meta["models"]["choices"],
       "table": "| `tmp-constant` | a throw-away constant |" in registry.STIFFNESS_MODELS.table(),
       "stiffness_models": "tmp-constant" in gearctl.stiffness.MODELS}
sys.stdout.write(json.dumps(out) + "\\n")
sys.stdout.flush()
sys.exit(main(["stiffness", "--model", "tmp-constant", "--json", "-q"]))
'''


def test_a_new_stiffness_model_needs_its_module_and_one_registration(tmp_path):
    """Add a model as docs/developing.md says -- its module, one register() line -- and check
    that the CLI's choices, the config schema, the docs table and mesh_stiffness all offer it
    (in a fresh interpreter, where the registration runs before anything reads the registry, as
    a line in gearctl/registry.py does)."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    (tmp_path / "tmp_model.py").write_text(_NEW_MODEL, encoding="utf-8")
    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": str(root), "GEARCTL_QUIET": "1"}
    run = subprocess.run([sys.executable, "-c", _PROBE, str(tmp_path)], capture_output=True,
                         text=True, env=env, timeout=120)
    assert run.returncode == 0, run.stderr
    first, rest = run.stdout.split("\n", 1)
    seen = json.loads(first)
    stiffness_flags = [f"{cmd} {flag}" for key, cmd, flag in CLI_FLAGS if key == "stiffness"]
    assert all(seen["flags"][f] for f in stiffness_flags), seen["flags"]
    assert seen["config_models"] and seen["table"] and seen["stiffness_models"]
    assert json.loads(rest)["k_mean_N_per_m"] == pytest.approx(7.5e8, rel=1e-12)


def test_docs_tables_are_the_registries():
    """docs/developing.md shows each registry's entries as Registry.table() prints them (a new
    entry fails here until the table is pasted: `python -c "from gearctl.registry import
    STIFFNESS_MODELS as r; print(r.table())"`)."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "developing.md").read_text(encoding="utf-8")
    for key, reg in registry.REGISTRIES.items():
        assert reg.table() in text, f"docs/developing.md lacks the {key} table (Registry.table())"
