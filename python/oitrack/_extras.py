"""Optional dependencies: the package extras and a clear error when one is missing."""
from __future__ import annotations

import importlib
from types import ModuleType

__all__ = ["MissingExtra", "require"]


class MissingExtra(ImportError):
    """An optional package (of a named extra, ``pip install 'oitrack[EXTRA]'``) is not installed."""


def require(module: str, extra: str, what: str) -> ModuleType:
    """Import ``module`` or raise :class:`MissingExtra` naming the extra that provides it."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtra(
            f"{what} needs {module}, which is not installed: pip install 'oitrack[{extra}]'",
            name=module,
        ) from exc
