"""Argument checks shared by the public functions.

Each check returns the value as a plain Python number and raises
`ParameterError` with a message that names the parameter, the range it
accepts and the value given, so a caller can fix the call from the message.
"""

from __future__ import annotations

import math
import numbers
import os
import sys
import warnings

import numpy as np


class ParameterError(TypeError, ValueError):
    """A bad keyword argument: unknown, of the wrong type or out of range.

    It is both a TypeError (Python's convention for a bad keyword) and a
    ValueError (what callers that validate input catch).
    """


def unknown_names(kind: str, unknown, known, *, others=(), advice: str = "") -> str:
    """The message for unknown option names: each with the closest name of
    `known` or `others` (the function's own keywords) where one is near
    ("unknown roundup parameter(s) pases (did you mean passes?); known: ..."),
    and `advice` ("; gamma is an option of ...") before the known names."""
    known = sorted(known)
    return (f"unknown {kind}(s) {with_hints(unknown, known + sorted(set(others) - set(known)))}"
            f"{advice}; known: {', '.join(known)}")


def with_hints(unknown, names) -> str:
    """`unknown`, sorted and comma-joined, each with the closest of `names`
    (other than itself) where one is near: "pases (did you mean passes?)"."""
    import difflib

    shown = []
    for name in sorted(unknown):
        close = difflib.get_close_matches(str(name), [n for n in names if n != name], n=1,
                                          cutoff=0.7)
        shown.append(f"{name} (did you mean {close[0]}?)" if close else str(name))
    return ", ".join(shown)


def keyword_checked(function=None, *, advice=None):
    """`function`, with an unknown keyword argument reported as a ParameterError
    that names its keyword options and the closest one, instead of Python's
    bare "got an unexpected keyword argument".

    ``@keyword_checked(advice=f)``: ``f(unknown names)`` returns more advice
    ("; gamma is an option of ...", or ""), put before the list of known names.
    """
    if function is None:
        return lambda function: keyword_checked(function, advice=advice)
    import functools
    import inspect

    parameters = inspect.signature(function).parameters
    options = [name for name, parameter in parameters.items()
               if parameter.kind == parameter.KEYWORD_ONLY]

    @functools.wraps(function)
    def checked(*args, **kwargs):
        unknown = [name for name in kwargs if name not in parameters]
        if unknown and not parameters:
            raise ParameterError(f"{function.__name__} takes no options; got "
                                 f"{', '.join(sorted(unknown))}")
        if unknown:
            raise ParameterError(unknown_names(
                f"{function.__name__} option", unknown, options or list(parameters),
                others=list(parameters), advice=advice(unknown) if advice else ""))
        return function(*args, **kwargs)

    return checked


def _is_number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _finite(value) -> bool:
    """np.isfinite for any real number, Python's big ints included (10**400 is not)."""
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def _shown(value) -> str:
    """`value` for a message: 300 for np.int64(300), and 1e+300 and 2**70 not spelled
    out in hundreds of digits."""
    if isinstance(value, (bool, np.bool_)) or not _is_number(value):
        return repr(value)
    if isinstance(value, numbers.Integral):
        number = int(value)
        if abs(number) >= 10**15:
            return f"about {'-' if number < 0 else ''}1e{len(str(abs(number))) - 1}"
        return str(number)
    return f"{float(value):.15g}"


def check_int(name: str, value, *, low: int | None = None, high: int | None = None) -> int:
    """`value` as an int within [low, high]; integral floats such as 3.0 are accepted."""
    given = value
    if not _is_number(value) or (not isinstance(value, numbers.Integral)
                                 and (not _finite(value) or int(value) != value)):
        raise ParameterError(f"{name} must be a whole number{_range(low, high)}, "
                             f"got {_shown(value)}")
    value = int(value)
    if (low is not None and value < low) or (high is not None and value > high):
        raise ParameterError(f"{name} must be a whole number{_range(low, high)}, "
                             f"got {_shown(given)}")
    if abs(value) > 2**31 - 1:  # counts of steps and passes: 10**400 would run forever
        raise ParameterError(f"{name} must be below 2**31, got {_shown(given)}")
    return value


#: The largest value any float parameter may take: the kernels compute in
#: float32, where products of larger ones overflow (a time step of 1e30 gave
#: streaks and no error).
FLOAT_PARAMETER_LIMIT = 1e6


def check_float(name: str, value, *, low: float | None = None, high: float | None = None,
                above: float | None = None) -> float:
    """`value` as a finite float within [low, high], and > `above` when that is given;
    never above FLOAT_PARAMETER_LIMIT."""
    if not _is_number(value) or not _finite(value):
        raise ParameterError(f"{name} must be a finite number{_range(low, high, above)}, "
                             f"got {_shown(value)}")
    value = float(value)
    if (low is not None and value < low) or (high is not None and value > high) \
            or (above is not None and not value > above):
        raise ParameterError(f"{name} must be a finite number{_range(low, high, above)}, "
                             f"got {_shown(value)}")
    if value > FLOAT_PARAMETER_LIMIT:
        raise ParameterError(f"{name} must be at most {FLOAT_PARAMETER_LIMIT:g} (the device "
                             f"computes in float32), got {_shown(value)}")
    return value


def check_bool(name: str, value) -> bool:
    """`value` as a bool: True, False, or the numbers 1 and 0."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if _is_number(value) and value in (0, 1):
        return bool(value)
    raise ParameterError(f"{name} must be true or false, got {value!r}")


def check_callback(name: str, value):
    """None, or something callable as ``value(done, total)``."""
    if value is not None and not callable(value):
        raise ParameterError(f"{name} must be a function called as {name}(done, total), or "
                             f"None; got {value!r}")
    return value


def check_seed(seed, name: str = "seed") -> int:
    """A seed for numpy's generators and the kernels' hashes: an int in [0, 2**32)."""
    if not isinstance(seed, numbers.Integral) or isinstance(seed, (bool, np.bool_)) \
            or not 0 <= seed < 2**32:
        raise ParameterError(f"{name} must be an integer between 0 and 2**32 - 1, got {seed!r}")
    return int(seed)


def _bound(value) -> str:
    """A range's end for a message: whole numbers in full (2147483647, not 2.14748e+09)."""
    return str(int(value)) if float(value).is_integer() and abs(value) < 10**15 \
        else f"{value:g}"


def _range(low, high, above=None) -> str:
    parts = []
    if above is not None:
        parts.append(f"> {_bound(above)}")
    if low is not None and high is not None:
        return f" from {_bound(low)} to {_bound(high)}"
    if low is not None:
        parts.append(f">= {_bound(low)}")
    if high is not None:
        parts.append(f"<= {_bound(high)}")
    return (" " + " and ".join(parts)) if parts else ""


_PACKAGE = os.path.dirname(os.path.abspath(__file__)) + os.sep


def warn_caller(message: str, category=UserWarning):
    """`warnings.warn` at the first frame outside pixmig_cl, however deep the call.

    The default filter then shows it once per line of the caller's code, and
    two checks of one call (a warp reads its image twice) warn once.
    """
    level, frame = 2, sys._getframe(1)
    while frame is not None and os.path.abspath(frame.f_code.co_filename).startswith(_PACKAGE):
        frame, level = frame.f_back, level + 1
    warnings.warn(message, category, stacklevel=level)
