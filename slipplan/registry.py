"""Small registries: the one list of the planner backends and of the speed commands.

A registry maps a name to a class with a ``name`` attribute. Classes register
themselves where they are defined (``@BACKENDS.register``), and everything that needs
the list (the problem file's choices, the command line's ``choices=``, :func:`compare`)
reads the registry, so that adding a backend or a speed command touches one module.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import Generic, TypeVar

from slipplan.errors import ProblemError
from slipplan.settings import closest

__all__ = ["Registry"]

T = TypeVar("T")


class Registry(Mapping[str, T], Generic[T]):
    """Name -> class, in registration order.

    Parameters
    ----------
    what : str
        What the entries are (``"backend"``, ``"controller"``), for error messages.
    key : str
        The key path an unknown name is reported under.
    loader : callable, optional
        Imports the modules that register the entries (called once, on first use), so
        that the registry is complete however the package was imported.
    """

    def __init__(self, what: str, key: str, loader: Callable[[], None] | None = None):
        self.what = what
        self.key = key
        self._entries: dict[str, T] = {}
        self._loader = loader

    def _load(self) -> None:
        if self._loader is not None:
            loader, self._loader = self._loader, None
            loader()

    def register(self, cls: T) -> T:
        """Class decorator: add ``cls`` under ``cls.name``."""
        name = cls.name  # type: ignore[attr-defined]
        if name in self._entries:  # pragma: no cover - a programming error
            raise ValueError(f"{self.what} {name!r} is registered twice")
        self._entries[name] = cls
        return cls

    def unregister(self, name: str) -> None:
        """Remove an entry (for tests that register a temporary one)."""
        self._load()
        del self._entries[name]

    def names(self) -> tuple[str, ...]:
        """The registered names, in registration order."""
        self._load()
        return tuple(self._entries)

    def get_checked(self, name: object, key: str | None = None) -> T:
        """The entry ``name``, or a ProblemError naming the known ones and the closest."""
        self._load()
        if isinstance(name, str) and name in self._entries:
            return self._entries[name]
        near = closest(str(name), self._entries)
        hint = f"; did you mean {near!r}?" if near else ""
        raise ProblemError(
            f"unknown {self.what} {name!r} (known: {', '.join(self._entries)}){hint}",
            key=key or self.key,
        )

    def __getitem__(self, name: str) -> T:
        self._load()
        return self._entries[name]

    def __iter__(self) -> Iterator[str]:
        self._load()
        return iter(self._entries)

    def __len__(self) -> int:
        self._load()
        return len(self._entries)
