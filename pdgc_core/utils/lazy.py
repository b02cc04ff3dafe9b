"""References ``"module:attr"`` resolved on first use, for the tables of policy kinds and
commands, and the one place where a missing optional dependency becomes the extra to install."""

from __future__ import annotations

import importlib
import sys
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from types import ModuleType
from typing import Any

__all__ = ["OPTIONAL_EXTRAS", "MissingExtra", "lazy_package", "missing_extra", "needs_extras", "resolve"]

# optional top-level modules -> the pdgc extra that installs them
OPTIONAL_EXTRAS = {"torch": "rl", "stable_baselines3": "rl"}


class MissingExtra(ValueError):
    """An optional dependency is not installed; the message names the extra to install."""


def missing_extra(err: ModuleNotFoundError, what: str) -> MissingExtra | None:
    """The :class:`MissingExtra` for ``err`` when it is a missing optional dependency
    (torch, stable-baselines3), else None: any other missing module is a real error."""
    root = (err.name or "").partition(".")[0]
    extra = OPTIONAL_EXTRAS.get(root)
    if extra is None:
        return None
    return MissingExtra(f"{what} needs {root}, which is not installed: pip install 'pdgc[{extra}]'")


@contextmanager
def needs_extras(what: str) -> Iterator[None]:
    """Turn a missing torch or stable-baselines3 inside the block into :class:`MissingExtra`
    (``what`` says who needed it); any other import error propagates unchanged."""
    try:
        yield
    except ModuleNotFoundError as err:
        missing = missing_extra(err, what)
        if missing is None:
            raise
        raise missing from None


def resolve(ref: str, what: str) -> Any:
    """The object ``attr`` of ``module`` for ``ref = "module:attr"``, importing the module
    now; a missing torch or stable-baselines3 raises :class:`MissingExtra` (``what`` says
    who needed it), any other import error propagates unchanged."""
    module, sep, attr = ref.partition(":")
    if not sep or not module or not attr:
        raise ValueError(f"bad reference {ref!r}; expected 'module:attr'")
    with needs_extras(what):
        loaded = importlib.import_module(module)
    return getattr(loaded, attr)


class _LazyPackage(ModuleType):
    """A package whose public names load from their modules on first use."""

    _exports: Mapping[str, str]

    def __getattr__(self, name: str) -> Any:  # only for names not found the usual way
        exports = self.__dict__.get("_exports", {})
        if name not in exports:
            raise AttributeError(f"module {self.__name__!r} has no attribute {name!r}")
        module, _, attr = exports[name].partition(":")
        value = getattr(importlib.import_module(module), attr)
        setattr(self, name, value)
        return value

    def __dir__(self) -> list[str]:
        return sorted(set(self.__dict__) | set(self.__dict__.get("_exports", {})))

    def __setattr__(self, name: str, value: Any) -> None:
        # importing the submodule pdgc_core.strategies.evaluate sets the package's attribute "evaluate"
        # to that module, hiding the function of the same name: keep the function, as an
        # eager "from pdgc_core.strategies.evaluate import evaluate" would
        exports = self.__dict__.get("_exports", {})
        if isinstance(value, ModuleType) and exports.get(name) == f"{value.__name__}:{name}":
            value = getattr(value, name, value)
        super().__setattr__(name, value)


def lazy_package(name: str, exports: Mapping[str, str]) -> None:
    """Make package ``name`` (call with ``__name__`` from its ``__init__``) load each of
    ``exports`` (public name -> ``"module:attr"``) on first use instead of at import."""
    package = sys.modules[name]
    package.__class__ = _LazyPackage
    package._exports = dict(exports)
