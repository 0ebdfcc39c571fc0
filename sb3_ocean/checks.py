"""Argument checks shared by every layer (standard library only, so any module may import it)."""

from __future__ import annotations

from collections.abc import Iterable
from typing import TypeVar

T = TypeVar("T")


def check_items(name: str, items: Iterable[object], kind: type[T], empty: str) -> list[T]:
    """``items`` as a list, refusing an empty one and any item that is not a ``kind``.

    :param name: the argument's name, used in the messages (``"scenarios"``, ``"cells"``)
    :param items: the items
    :param kind: the class every item must be an instance of
    :param empty: the whole message for an empty ``items`` (what to give instead)
    :return: the items, in order
    :raises ValueError: ``empty``, or ``"<name>[i] must be a <kind>, got <type>"``
    """
    out = list(items)
    if not out:
        raise ValueError(empty)
    for i, item in enumerate(out):
        if not isinstance(item, kind):
            raise ValueError(f"{name}[{i}] must be a {kind.__name__}, got {type(item).__name__}")
    return out  # type: ignore[return-value]
