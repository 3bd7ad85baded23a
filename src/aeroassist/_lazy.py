"""A module imported on first use: ``ca = lazy_module("casadi")`` at the top of a module whose
classes need CasADi only when a model is evaluated, so that building a problem (``aeroassist
orbit``, the configuration checks) does not pay CasADi's import time."""

from __future__ import annotations

import importlib
import types

__all__ = ["lazy_exports", "lazy_module"]


class _LazyModule(types.ModuleType):
    """Stands for a module until an attribute is read, then imports it and forwards to it."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.__dict__["_target"] = None

    def __getattr__(self, attr: str):
        target = self.__dict__["_target"]
        if target is None:
            target = importlib.import_module(self.__name__)
            self.__dict__["_target"] = target
        return getattr(target, attr)


def lazy_module(name: str) -> types.ModuleType:
    """A stand-in for module ``name`` that imports it when first used."""
    return _LazyModule(name)


def lazy_exports(package: str, names: dict[str, str], public: list[str]):
    """``(__getattr__, __dir__)`` for a package whose public ``names`` (name -> submodule) are
    imported on first use (PEP 562): importing one submodule does not import them all."""
    namespace = importlib.import_module(package).__dict__

    def __getattr__(name: str):
        module = names.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f".{module}", package), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(public))

    return __getattr__, __dir__
