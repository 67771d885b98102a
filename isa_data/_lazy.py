"""Lazy attributes of a package (PEP 562): public names imported on first use.

``import isa_data`` and ``isa-data --help`` must answer at once, so the package top level
and the heavier subpackages name their public objects here and import the module that
defines one only when it is first looked up.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["attach"]


def attach(
    package: str, namespace: dict[str, Any], names: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` for ``package`` whose ``names`` map a public name
    to the submodule (relative, without the leading dot) that defines it.

    A name equal to its submodule is the submodule itself. The value found is stored in
    ``namespace`` (the package's globals), so each name is imported once.
    """

    def __getattr__(name: str) -> Any:
        try:
            module = names[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        mod = importlib.import_module(f".{module}", package)
        value = mod if name == module else getattr(mod, name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted({*namespace, *names})

    return __getattr__, __dir__
