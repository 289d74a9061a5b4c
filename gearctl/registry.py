"""One registry per extension point: stiffness models, plants, laws, load cases (issue 14.1).

Each :class:`Registry` maps a name to an :class:`Entry`: a factory (imported lazily, so this
module stays cheap to import), a one-line description for ``--help`` and docs tables, and the
type the factory returns. Adding a stiffness model, a plant, a law or a load case means writing
its module and one ``register(...)`` call below (see docs/developing.md).

Registries
----------
STIFFNESS_MODELS
    ``build(name, pair, **opts) -> gearctl.stiffness.MeshStiffness``.
PLANTS
    ``build(name, pair, stiffness, **opts) -> gearctl.symbolic.UnderactuatedSystem``.
LAWS
    ``build(name, pair, stiffness, **opts) -> gearctl.sim.closed_loop.Controller``.
LOAD_CASES
    ``build(name, duration=20.0, seed=0) -> gearctl.sim.loads.Load`` (names "1", "2", "3").

Where the choice lists still are literals in other modules (CLI flags, config schema), the
contract test ``tests/test_registry.py`` checks that every list equals its registry, so a new
entry cannot be forgotten in one of them.

Layering: this module imports nothing of gearctl but :mod:`gearctl.errors` -- not even lazily;
every factory is a ``"module:function"`` string resolved on first use -- so it sits in the base
layer and every layer may read it (``gearctl.stiffness.MODELS`` and
``gearctl.sim.controllers.CONTROLLERS`` are :meth:`Registry.live_names` views of it).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from gearctl.errors import InputError

__all__ = ["LAWS", "LOAD_CASES", "PLANTS", "REGISTRIES", "STIFFNESS_MODELS", "Entry", "Names",
           "Registry"]


@dataclass(frozen=True)
class Entry:
    """One registered extension.

    Attributes
    ----------
    name : str
        The name users type (CLI choice, TOML value).
    factory : str
        ``"module:function"`` building it (imported on first use).
    description : str
        One line for ``--help`` and the docs tables.
    result_type : str
        ``"module:Class"`` the factory returns (checked by the contract test).
    defaults : dict
        Keyword arguments always passed to the factory (e.g. ``model=name``).
    """

    name: str
    factory: str
    description: str
    result_type: str
    defaults: tuple[tuple[str, Any], ...] = ()

    def load(self) -> Callable[..., Any]:
        """The factory callable."""
        mod, _, attr = self.factory.partition(":")
        return getattr(importlib.import_module(mod), attr)

    def type(self) -> type:
        """The documented result type."""
        mod, _, attr = self.result_type.partition(":")
        return getattr(importlib.import_module(mod), attr)

    def build(self, *args: Any, **kwargs: Any) -> Any:
        """Call the factory with the entry's defaults and ``kwargs``."""
        return self.load()(*args, **{**dict(self.defaults), **kwargs})


class Registry:
    """Named extensions of one kind (ordered as registered).

    Parameters
    ----------
    kind : str
        What the entries are ("stiffness model", "plant", ...), used in error messages.
    """

    def __init__(self, kind: str):
        self.kind = kind
        self._entries: dict[str, Entry] = {}

    def register(self, name: str, factory: str, description: str, result_type: str,
                 **defaults: Any) -> Entry:
        """Add an entry; a second entry with the same name is an error."""
        if not isinstance(name, str) or not name:
            raise InputError(f"{self.kind} name must be a non-empty string (got {name!r})")
        if name in self._entries:
            raise InputError(f"{self.kind} {name!r} is already registered")
        for label, ref in (("factory", factory), ("result_type", result_type)):
            if ":" not in ref:
                raise InputError(f"{self.kind} {name!r}: {label} must be 'module:attribute' "
                                 f"(got {ref!r})")
        entry = Entry(name, factory, description, result_type, tuple(sorted(defaults.items())))
        self._entries[name] = entry
        return entry

    def names(self) -> tuple[str, ...]:
        """Registered names, in registration order (use as ``choices=``)."""
        return tuple(self._entries)

    def get(self, name: Any) -> Entry:
        """The entry called ``name``; InputError listing the choices otherwise."""
        key = str(name)
        if key not in self._entries:
            raise InputError(f"unknown {self.kind} {name!r}; choose one of {list(self._entries)}")
        return self._entries[key]

    def build(self, name: Any, *args: Any, **kwargs: Any) -> Any:
        """Build the entry ``name`` (see the module docstring for each registry's arguments)."""
        return self.get(name).build(*args, **kwargs)

    def help(self) -> str:
        """``name: description`` of every entry, for ``--help`` texts."""
        return "; ".join(f"{e.name}: {e.description}" for e in self._entries.values())

    def table(self) -> str:
        """A Markdown table (name | description | returns) for the docs."""
        rows = ["| name | description | returns |", "|---|---|---|"]
        rows += [f"| `{e.name}` | {e.description} | `{e.result_type.split(':')[1]}` |"
                 for e in self._entries.values()]
        return "\n".join(rows)

    def live_names(self) -> Names:
        """A read-only, always current sequence of the names (for module-level choice lists of
        lower layers: an entry registered later is in it, unlike a tuple taken at import)."""
        return Names(self)

    def unregister(self, name: str) -> Entry:
        """Remove the entry ``name`` and return it (for tests and plug-ins; InputError if absent)."""
        entry = self.get(name)
        del self._entries[entry.name]
        return entry

    def __iter__(self) -> Iterator[Entry]:
        return iter(self._entries.values())

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}, {list(self._entries)})"


_MESH = "gearctl.stiffness.result:MeshStiffness"
STIFFNESS_MODELS = Registry("stiffness model")
STIFFNESS_MODELS.register("energy", "gearctl.stiffness:mesh_stiffness",
                          "potential energy of the teeth (Yang/Tian), body rigid", _MESH,
                          model="energy")
STIFFNESS_MODELS.register("energy-foundation", "gearctl.stiffness:mesh_stiffness",
                          "energy method with fillet foundation (Sainsot), 1.4 <= h_f <= 7", _MESH,
                          model="energy-foundation")
STIFFNESS_MODELS.register("iso6336", "gearctl.stiffness:mesh_stiffness",
                          "ISO 6336-1 Method B, c' and c_gamma_alpha", _MESH, model="iso6336")
STIFFNESS_MODELS.register("fe", "gearctl.stiffness:mesh_stiffness",
                          "2-D finite elements (shipped data or gmsh + scikit-fem)", _MESH,
                          model="fe")

_UAS = "gearctl.symbolic.underactuated:UnderactuatedSystem"
PLANTS = Registry("plant")
PLANTS.register("2dof", "gearctl.models.pair2dof:pair2dof",
                "2-DOF torsional pair (thesis Eqs. 5.60-5.62)", _UAS)
PLANTS.register("6dof", "gearctl.models.pair6dof:pair6dof",
                "6-DOF pair with bearings (thesis Eqs. 5.49-5.54)", _UAS)

_CTRL = "gearctl.sim.closed_loop:Controller"
LAWS = Registry("law")
LAWS.register("baseline", "gearctl.sim.controllers:registry_law",
              "PI speed loop on the pinion (the thesis' baseline)", _CTRL, kind="baseline")
LAWS.register("pinion", "gearctl.sim.controllers:registry_law",
              "input-output linearisation, collocated output theta1", _CTRL, kind="pinion")
LAWS.register("gear", "gearctl.sim.controllers:registry_law",
              "input-output linearisation of the gear angle, with integral action", _CTRL,
              kind="gear")

_LOAD = "gearctl.sim.loads:Load"
LOAD_CASES = Registry("load case")
LOAD_CASES.register("1", "gearctl.sim.loads:registry_case", "constant 20 N*m (thesis case 1)",
                    _LOAD, case=1)
LOAD_CASES.register("2", "gearctl.sim.loads:registry_case",
                    "20 N*m + 1 N*m sine at 1 Hz (thesis case 2)", _LOAD, case=2)
LOAD_CASES.register("3", "gearctl.sim.loads:registry_case",
                    "random 19-21 N*m held 10 ms (thesis case 3)", _LOAD, case=3)

#: Every registry by extension point.
REGISTRIES: dict[str, Registry] = {"stiffness": STIFFNESS_MODELS, "plant": PLANTS, "law": LAWS,
                                   "load_case": LOAD_CASES}



class Names(Sequence):
    """Live view of a :class:`Registry`'s names: a sequence equal to ``registry.names()`` at
    every moment (``in``, iteration, ``len``, indexing; compares equal to that tuple)."""

    def __init__(self, registry: Registry):
        self._registry = registry

    def __getitem__(self, index: Any) -> Any:
        return self._registry.names()[index]

    def __len__(self) -> int:
        return len(self._registry)

    def __contains__(self, name: object) -> bool:
        return name in self._registry

    def __eq__(self, other: object) -> bool:
        if isinstance(other, (Sequence, Names)) and not isinstance(other, str):
            return tuple(self) == tuple(other)
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return repr(self._registry.names())
