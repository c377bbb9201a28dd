"""What the fixtures that start servers and robots share: stop everything they started."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, Protocol, TypeVar


class Stoppable(Protocol):
    def stop(self) -> Any: ...


T = TypeVar("T", bound=Stoppable)


@contextmanager
def stopped_at_the_end(make: Callable[..., T]) -> Iterator[Callable[..., T]]:
    """A factory that calls ``make`` and remembers what it made; on leaving (in a
    ``finally``), ``stop()`` on every one of them, in the order they were made."""
    started: list[T] = []

    def start(*args: Any, **kwargs: Any) -> T:
        thing = make(*args, **kwargs)
        started.append(thing)
        return thing

    try:
        yield start
    finally:
        for thing in started:
            thing.stop()
