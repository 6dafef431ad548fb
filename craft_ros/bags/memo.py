"""Read each bag once in a run whose finished bags do not change (`craft demo` inspects,
mixes three times and exports the same bags): results kept per bag, opt-in.

Outside `once_per_bag()` nothing is kept. Inside, a result is reused only while every file of
the bag has the size and modification time it had when it was computed.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Hashable, Iterator
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")
_store: dict[tuple[Hashable, ...], Any] | None = None


@contextlib.contextmanager
def once_per_bag() -> Iterator[None]:
    """Within: remembered() computes each (what, bag, arguments) once."""
    global _store
    previous = _store
    _store = {} if previous is None else previous
    try:
        yield
    finally:
        _store = previous


def _fingerprint(bag: Path) -> tuple[tuple[str, int, int], ...]:
    try:
        return tuple((p.name, st.st_size, st.st_mtime_ns) for p in sorted(bag.iterdir())
                     if p.is_file() and (st := p.stat()))
    except OSError:
        return ()


def remembered(what: str, bag: Path, args: Hashable, compute: Callable[[], T]) -> T:
    """compute(), or its earlier result for this unchanged bag inside once_per_bag()."""
    if _store is None:
        return compute()
    bag = Path(bag)
    key = (what, str(bag.resolve()), args, _fingerprint(bag))
    if key not in _store:
        _store[key] = compute()
    result: T = _store[key]
    return result
