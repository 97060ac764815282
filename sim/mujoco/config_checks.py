"""Type checks of configuration dataclasses and seeds, before any range check or simulation.

A frozen configuration (:class:`sim.mujoco.episode_types.EpisodeConfig`,
:class:`sim.mujoco.contact.ContactSettings`) declares each field's type. Python does not enforce
it, and a range check written for floats lets everything else through: an integer ``-1`` skipped
``isinstance(v, float)`` and gave a false ``SLIPPED``, a string compared with a number raised a
bare ``TypeError`` deep in a constructor, a dict stood where a settings object belongs. So every
field is checked against its annotation first and numbers are normalised (an ``int`` or numpy
scalar where a ``float`` is declared becomes that float, so the range checks see it):

* ``float``: a real number (not a bool), finite;
* ``int``: an integral number (not a bool, not a float);
* ``bool``: ``True``/``False`` (or a numpy bool);
* ``str``: a string;
* ``X | None``: ``None`` or an ``X``;
* ``tuple[float, float]`` (fixed length): that many finite reals; ``tuple[int, ...]``: any
  number of integers;
* a class: an instance of it (a dict is not a ``ContactSettings``).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import types
import typing
from typing import Any

import numpy as np

__all__ = ["check_seed", "check_typed_fields"]


def _is_real(v: object) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool | np.bool_)


def _coerce(value: Any, hint: Any, where: str, error: type[Exception]) -> Any:
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _coerce(value, inner, where, error)
    if hint is float:
        if not _is_real(value):
            raise error(f"{where} must be a number, got {value!r} ({type(value).__name__})")
        v = float(value)
        if not math.isfinite(v):
            raise error(f"{where} must be finite, got {value!r}")
        return v
    if hint is int:
        if not (isinstance(value, numbers.Integral) and not isinstance(value, bool | np.bool_)):
            raise error(f"{where} must be an integer, got {value!r} ({type(value).__name__})")
        return int(value)
    if hint is bool:
        if not isinstance(value, bool | np.bool_):
            raise error(f"{where} must be True or False, got {value!r} "
                        f"({type(value).__name__})")
        return bool(value)
    if hint is str:
        if not isinstance(value, str):
            raise error(f"{where} must be a string, got {value!r} ({type(value).__name__})")
        return value
    if origin is tuple:
        args = typing.get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:  # tuple[T, ...]: any length
            if not isinstance(value, tuple | list | np.ndarray):
                raise error(f"{where} must be a sequence, got {value!r}")
            return tuple(_coerce(v, args[0], f"{where}[{i}]", error) for i, v in enumerate(value))
        if not isinstance(value, tuple | list | np.ndarray) or len(value) != len(args):
            raise error(f"{where} must be a sequence of {len(args)} numbers, got {value!r}")
        return tuple(_coerce(v, a, f"{where}[{i}]", error)
                     for i, (v, a) in enumerate(zip(value, args, strict=True)))
    if isinstance(hint, type):
        if not isinstance(value, hint):
            raise error(f"{where} must be a {hint.__name__}, got {type(value).__name__} "
                        f"{value!r}")
        return value
    return value


def check_typed_fields(instance: object, error: type[Exception]) -> None:
    """Check every field of a frozen dataclass against its annotation, normalising numbers.

    Args:
        instance: The dataclass instance (called from its ``__post_init__``).
        error: The exception class to raise (the package's named error).

    Raises:
        error: A field whose value does not have the declared type; the message names the
            field and the value.
    """
    cls = type(instance)
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(instance):
        value = getattr(instance, f.name)
        coerced = _coerce(value, hints[f.name], f"{cls.__name__}.{f.name}", error)
        if coerced is not value:
            object.__setattr__(instance, f.name, coerced)


def check_seed(seed: object, error: type[Exception]) -> int:
    """``seed`` as an ``int`` >= 0 (a numpy integer is accepted).

    Raises:
        error: A bool, a float, a string, a negative number or anything else.
    """
    if not isinstance(seed, numbers.Integral) or isinstance(seed, bool | np.bool_):
        raise error(f"seed must be a non-negative integer, got {seed!r} ({type(seed).__name__})")
    if int(seed) < 0:
        raise error(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)
