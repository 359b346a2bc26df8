"""``DASK_*`` environment settings checked against Dask's own configuration schemas before a cluster starts.

Dask reads ``DASK_*`` variables at import (``DASK_DISTRIBUTED__WORKER__MEMORY__TARGET=0.5`` is the setting
``distributed.worker.memory.target``) and uses most of them only where they apply: a malformed worker setting
surfaces in the worker processes, which fail to start, and the local cluster gives up on them only after its own
start-up timeouts (83 s, and 256 s in one run, on a shared 2-core machine). Dask and distributed ship the schema of
their settings (``dask-schema.yaml``, ``distributed-schema.yaml``, JSON Schema in YAML); each variable's value is
validated here against the schema node of its setting, with ``jsonschema``, so that the study refuses it at once,
naming it. A setting the schemas do not describe (a key of another package, a misspelled one, which dask ignores)
is left alone, and so is everything when ``jsonschema`` is not installed (it comes with the ``dask`` extra): the
cluster's own failure then names the setting, later (:func:`tracking.studies.montecarlo.cluster.dask_settings_error`).
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Mapping
from pathlib import Path

from tracking.errors import TrackingError

SCHEMAS = (("dask", "dask-schema.yaml"), ("distributed", "distributed-schema.yaml"))
"""(package, file) of the schemas read; ``distributed``'s describes the settings under ``distributed.``."""


def _schemas() -> list[dict]:
    import yaml

    out = []
    for package, name in SCHEMAS:
        try:
            module = importlib.import_module(package)
        except ImportError:
            continue
        path = Path(module.__file__).parent / name
        if path.is_file():
            out.append(yaml.safe_load(path.read_text()))
    return out


def _node(schema: dict, path: list[str]) -> dict | None:
    """The schema of the setting at ``path`` (dask treats ``_`` and ``-`` in a key alike), or None."""
    node = schema
    for key in path:
        props = node.get("properties") if isinstance(node, Mapping) else None
        if not isinstance(props, Mapping):
            return None
        for candidate in (key, key.replace("_", "-"), key.replace("-", "_")):
            if candidate in props:
                node = props[candidate]
                break
        else:
            return None
    return node


def _expected(node: dict):
    return {k: v for k, v in node.items() if k not in ("description", "title")}


def _short(text: str, limit: int = 160) -> str:
    text = " ".join(text.split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _leaves(tree, prefix=()):
    if isinstance(tree, Mapping):
        for k, v in tree.items():
            yield from _leaves(v, prefix + (str(k),))
    else:
        yield list(prefix), tree


def check_dask_environment(environ: Mapping[str, str] | None = None) -> None:
    """Refuse a ``DASK_*`` variable whose value its setting's schema rejects (module docstring).

    Raises
    ------
    TrackingError
        Naming the variable, its value and what the schema expects.
    """
    environ = os.environ if environ is None else environ
    settings = {k: v for k, v in environ.items() if k.startswith("DASK_")}
    if not settings:
        return
    try:
        import dask.config
        import jsonschema
    except ImportError:
        return
    schemas = _schemas()
    for name, raw in sorted(settings.items()):
        for path, value in _leaves(dask.config.collect_env({name: raw})):
            for schema in schemas:
                node = _node(schema, path)
                if node is None:
                    continue
                try:
                    jsonschema.validate(value, node)
                except jsonschema.ValidationError as exc:
                    raise TrackingError(f"the Dask setting {name}={raw!r} from the environment is not usable "
                                        f"({'.'.join(path)}: {_short(exc.message)}; its schema: "
                                        f"{_short(repr(_expected(node)))})") from None
                except jsonschema.SchemaError:
                    continue
