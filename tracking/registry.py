"""One registry type for every kind of extension (methods, filters): :class:`Registry`, a read-only mapping
name → entry to its users, with the entry points of its group read once, on the first lookup."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from importlib.metadata import entry_points

from tracking.errors import TrackingError


class Registry(Mapping):
    """Name → entry of one kind (``"method"``, ``"filter"``), built-ins first, then registrations in order.

    Parameters
    ----------
    kind : str
        What the entries are, for messages.
    group : str
        Entry point group read on the first lookup (``vlp_track.methods``, ``vlp_track.filters``).
    builtins : mapping
        The entries present from the start.
    check : callable ``check(name, entry)``
        Raises :class:`~tracking.errors.TrackingError` for an entry that cannot be registered under ``name``.
    adopt : callable ``adopt(registry, name, obj)``
        Registers what entry point ``name`` loaded (``obj``), or raises TrackingError if it is not an entry.
    """

    def __init__(self, kind: str, group: str, builtins: Mapping, check: Callable[[str, object], None],
                 adopt: Callable[[Registry, str, object], None]) -> None:
        self.kind, self.group = kind, group
        self._check, self._adopt = check, adopt
        self._entries: dict = {}
        for name, entry in builtins.items():
            check(name, entry)
            self._entries[name] = entry
        self._entry_points_loaded = False

    def _load_entry_points(self) -> None:
        if self._entry_points_loaded:
            return
        self._entry_points_loaded = True
        for ep in entry_points(group=self.group):
            self._adopt(self, ep.name, ep.load())

    def register(self, name: str, entry, *, replace: bool = False):
        """Add ``entry`` under ``name``; a name taken by another entry needs ``replace=True``. Returns ``entry``."""
        self._check(name, entry)
        old = self._entries.get(name)
        if old is not None and old is not entry and not replace:
            raise TrackingError(f"a {self.kind} named {name!r} is already registered (pass replace=True to "
                                "replace it)")
        self._entries[name] = entry
        return entry

    def unregister(self, name: str) -> None:
        """Remove ``name`` (no error if absent)."""
        self._entries.pop(name, None)

    def lookup(self, name: str):
        """The entry of ``name`` (case and surrounding blanks ignored); an unknown name lists the valid ones."""
        key = name.strip().lower() if isinstance(name, str) else name
        try:
            return self[key]
        except (KeyError, TypeError):
            raise TrackingError(f"{self.kind} must be one of {', '.join(self.names())}, got {name!r}") from None

    def names(self) -> tuple[str, ...]:
        """The registered names, built-ins first."""
        return tuple(self)

    def __getitem__(self, name: str):
        self._load_entry_points()
        return self._entries[name]

    def __iter__(self) -> Iterator[str]:
        self._load_entry_points()
        return iter(list(self._entries))

    def __len__(self) -> int:
        self._load_entry_points()
        return len(self._entries)
