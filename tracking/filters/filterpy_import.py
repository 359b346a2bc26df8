"""filterpy's Kalman filters without the import of ``scipy.stats`` and ``scipy.ndimage`` they never use here.

``import filterpy.kalman`` runs ``filterpy/__init__.py``, which imports every subpackage: ``filterpy.stats``
(``from scipy.stats import norm, multivariate_normal``: 0.3-1 s, most of it scipy parsing docstrings) and
``filterpy.discrete_bayes`` (``scipy.ndimage``: 0.05-0.2 s). The filters themselves only bind
``filterpy.stats.logpdf``, called when a log-likelihood is asked for — never on our path. Both subpackages'
``__init__`` is a single ``from .<module> import *``, so before filterpy is first imported they are registered
as :class:`DeferredPackage` stand-ins: packages on the same directory, whose names are filled from the real module
the first time one is asked for (``filterpy.stats.logpdf`` is a forwarding function until then). filterpy itself is
not copied or patched; if it was imported before this module, nothing is changed.

Measured with ``python -X importtime -c "import tracking.filters.filterpy_import"``: scipy.stats, scipy.sparse
and scipy.ndimage are no longer imported (``tests/tracking/test_filterpy_import.py``).
"""

from __future__ import annotations

import importlib
import importlib.machinery
import importlib.util
import os
import sys
import types

__all__ = ["DEFERRED", "DeferredPackage", "ExtendedKalmanFilter", "MerweScaledSigmaPoints", "UnscentedKalmanFilter",
           "defer_filterpy_extras"]

DEFERRED = {"filterpy.stats": ("stats", ("logpdf",)), "filterpy.discrete_bayes": ("discrete_bayes", ())}
"""Deferred subpackage → (its one module, names bound eagerly as forwarders because filterpy's modules import them
with ``from … import`` at their own import)."""


class DeferredPackage(types.ModuleType):
    """Stand-in for a package whose ``__init__`` is ``from .<module> import *``: same ``__path__``, so its modules
    import normally; the star names are copied from ``<module>`` on the first attribute that is missing."""

    def __init__(self, name: str, path: str, module: str, forwarded=()):
        super().__init__(name)
        spec = importlib.machinery.ModuleSpec(name, None, is_package=True)
        spec.submodule_search_locations = [path]
        self.__spec__ = spec
        self.__path__ = [path]
        self.__file__ = os.path.join(path, "__init__.py")
        self.__package__ = name
        self.deferred_module = f"{name}.{module}"
        self.forwarded = tuple(forwarded)
        for fname in forwarded:
            setattr(self, fname, self._forwarder(fname))

    def _forwarder(self, fname: str):
        def forward(*args, **kwargs):
            return getattr(self.load(), fname)(*args, **kwargs)
        forward.__name__ = forward.__qualname__ = fname
        forward.__doc__ = f"Forwards to {self.deferred_module}.{fname} (imported at the first call)."
        return forward

    def load(self) -> types.ModuleType:
        """Import the real module and copy its star names (as ``from .<module> import *`` would); returns it."""
        real = importlib.import_module(self.deferred_module)
        names = getattr(real, "__all__", None)
        if names is None:
            names = [k for k in vars(real) if not k.startswith("_")]
        for k in names:
            if k not in self.forwarded:
                setattr(self, k, getattr(real, k))
        return real

    def __getattr__(self, name: str):
        if name.startswith("__") and name != "__all__":
            raise AttributeError(name)
        real = self.load()
        if name == "__all__":
            return list(getattr(real, "__all__", [k for k in vars(real) if not k.startswith("_")]))
        if name in self.__dict__:
            return self.__dict__[name]
        try:
            return getattr(real, name)
        except AttributeError:
            raise AttributeError(f"module {self.__name__!r} has no attribute {name!r}") from None


def defer_filterpy_extras() -> bool:
    """Register the :data:`DEFERRED` stand-ins unless filterpy (or one of them) is already imported; True if it did.
    Does not execute filterpy (``find_spec`` of a top-level package only locates it)."""
    if "filterpy" in sys.modules or any(name in sys.modules for name in DEFERRED):
        return False
    spec = importlib.util.find_spec("filterpy")
    if spec is None or not spec.submodule_search_locations:
        return False
    root = list(spec.submodule_search_locations)[0]
    for name, (module, _) in DEFERRED.items():
        path = os.path.join(root, name.rsplit(".", 1)[1])
        if not os.path.isfile(os.path.join(path, module + ".py")):
            return False
    for name, (module, forwarded) in DEFERRED.items():
        sys.modules[name] = DeferredPackage(name, os.path.join(root, name.rsplit(".", 1)[1]), module, forwarded)
    return True


defer_filterpy_extras()
_kalman = importlib.import_module("filterpy.kalman")
ExtendedKalmanFilter = _kalman.ExtendedKalmanFilter
MerweScaledSigmaPoints = _kalman.MerweScaledSigmaPoints
UnscentedKalmanFilter = _kalman.UnscentedKalmanFilter
