"""One table per kind of pluggable part (networks, datasets, losses, regimes, peers, backends): a name picks a
part, and an unknown name is one line naming the kind, the name and the choices.

    LOSSES = Registry("loss")

    @LOSSES.register("l1")
    class L1Loss(nn.Module): ...

    LOSSES.register("l2", L2Loss)
    LOSSES["l3"]  # UnknownName: unknown loss 'l3' (valid: l1, l2)

Callers read a registry (`reg[name]`, `name in reg`, `reg.names()`, iteration in the order parts were
registered); only `register` adds to it, and a name is registered once.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping
from typing import Generic, TypeVar, overload

from cream.errors import CreamError

T = TypeVar("T")
P = TypeVar("P")


class UnknownName(CreamError, ValueError):
    """A name no part of a registry has (a bad value of the config key that picks the part)."""


class Registry(Generic[T]):
    """A named table of one kind of part, read-only to its callers."""

    def __init__(
        self,
        kind: str,
        parts: Mapping[str, T] | Iterable[tuple[str, T]] = (),
        *,
        hint: str = "",
        error: type[CreamError] = UnknownName,
    ) -> None:
        """kind: what a part is, in messages ('loss', 'slam.backend'); hint: another accepted form, after
        the choices ('or a train.py checkpoint path'); error: the CreamError type an unknown name raises."""
        self.kind, self.hint, self.error = kind, hint, error
        self._parts: dict[str, T] = {}
        for name, part in parts.items() if isinstance(parts, Mapping) else parts:
            self.register(name, part)

    @overload
    def register(self, name: str) -> Callable[[P], P]: ...
    @overload
    def register(self, name: str, part: T) -> T: ...
    def register(self, name, part=None):
        """Add `part` under `name` (or, without `part`, a decorator that adds what it decorates)."""
        if part is None:
            return lambda decorated: self.register(name, decorated)
        if name in self._parts:
            raise ValueError(f"{self.kind} {name!r} is registered twice")
        self._parts[name] = part
        return part

    def unknown(self, name: object, *, where: str = "", also: Iterable[str] = ()) -> CreamError:
        """The one-line error for a name that is not here: `where` says which key gave it ('in backends'),
        `also` lists other names its caller accepts ('auto'), before this registry's (sorted)."""
        choices = ", ".join([*also, *sorted(self._parts)])
        hint = f", {self.hint}" if self.hint else ""
        return self.error(
            f"unknown {self.kind} {name!r}{f' {where}' if where else ''} (valid: {choices}{hint})"
        )

    def lookup(self, name: object, *, where: str = "", also: Iterable[str] = ()) -> T:
        """The part registered as `name`; the registry's one-line error otherwise."""
        if not isinstance(name, str) or name not in self._parts:
            raise self.unknown(name, where=where, also=also)
        return self._parts[name]

    def __getitem__(self, name: str) -> T:
        return self.lookup(name)

    def names(self) -> tuple[str, ...]:
        """The registered names, in the order they were registered."""
        return tuple(self._parts)

    def items(self) -> tuple[tuple[str, T], ...]:
        return tuple(self._parts.items())

    def values(self) -> tuple[T, ...]:
        return tuple(self._parts.values())

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name in self._parts

    def __iter__(self) -> Iterator[str]:
        return iter(tuple(self._parts))

    def __len__(self) -> int:
        return len(self._parts)

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}: {', '.join(self._parts)})"


__all__ = ["Registry", "UnknownName"]
