"""Heavy scipy subpackages imported at their first use, not at start-up.

``lazy_module(name)`` is the standard library's recipe (``importlib.util.LazyLoader``): the module object is bound
at the importing module's top (so the dependency stays visible there), its code runs at the first attribute access.
Used for ``scipy.optimize`` (0.2-0.6 s to import, measured with ``python -X importtime``: it pulls in
``scipy.sparse`` and ``scipy.spatial``), needed only by the least-squares position fixes, and
``scipy.spatial``, needed only by 3-D recordings. (Name a top-level subpackage: finding a submodule imports its
parent.)
"""

from __future__ import annotations

import importlib.util
import sys
import types

__all__ = ["lazy_module"]


def lazy_module(name: str) -> types.ModuleType:
    """``name`` as a module whose code runs at its first attribute access; the module itself if it is already
    imported (or being imported)."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.find_spec(name)
    if spec is None or spec.loader is None:
        raise ModuleNotFoundError(f"No module named {name!r}", name=name)
    loader = importlib.util.LazyLoader(spec.loader)
    spec.loader = loader
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    loader.exec_module(module)
    return module
