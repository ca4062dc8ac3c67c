"""``cached_attribute``: :func:`functools.cached_property` without its lock.

On Python 3.11 ``cached_property`` takes a lock on every first access (3.12 removed it, as unsound and
slow); a catalog refit creates hundreds of thousands of fit inputs, match records and fit results and
reads each cached value about once, so the lock cost more than the values.  This descriptor does what
3.12's does: compute on first access and store the value in the instance's ``__dict__`` (frozen dataclasses
included), where later accesses find it without calling the descriptor.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Generic, TypeVar, overload

T = TypeVar("T")


class cached_attribute(Generic[T]):  # noqa: N801 - named like the functools decorator it replaces
    """Decorate a method without arguments: its value is computed once per instance."""

    def __init__(self, method: Callable[[Any], T]):
        self.method = method
        self.name = method.__name__
        self.__doc__ = method.__doc__

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    @overload
    def __get__(self, instance: None, owner: type | None = None) -> cached_attribute[T]: ...

    @overload
    def __get__(self, instance: object, owner: type | None = None) -> T: ...

    def __get__(self, instance, owner=None):
        if instance is None:
            return self
        value = self.method(instance)
        instance.__dict__[self.name] = value
        return value
