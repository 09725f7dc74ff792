"""The number checks every numeric setting goes through, wherever it is read: require_int, require_number.

cream.settings uses them for config keys (a node typed against its schema: cream.settings.nodes.typed),
cream.runtime and cream.pose for what a checkpoint or a file records; so they sit on the ground floor.
"""

from __future__ import annotations

import math
from typing import Any

from cream.errors import CreamError


# ----- numbers: every numeric setting, wherever it is read (config keys, what a checkpoint records) -----
def is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def is_number(value: Any) -> bool:
    """An int or a float (NaN and inf included: require_number tells them apart), never a bool."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def require_int(value: Any, key: str, minimum: int, example: str | None = None) -> int:
    if not is_int(value) or value < minimum:
        fix = f" (e.g. {key}={example})" if example is not None else ""
        raise CreamError(f"{key} must be an integer >= {minimum}, got {value!r}{fix}")
    return value


def _bound(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


def _range(gt: float | None, ge: float | None, lt: float | None, le: float | None) -> str:
    """`> 0`, `>= 0`, `<= 1`, or `in (0, 1]` for the bounds given."""
    lo = f"({_bound(gt)}" if gt is not None else f"[{_bound(ge)}" if ge is not None else None
    hi = f"{_bound(lt)})" if lt is not None else f"{_bound(le)}]" if le is not None else None
    if lo and hi:
        return f"in {lo}, {hi}"
    if lo:
        return f"> {lo[1:]}" if gt is not None else f">= {lo[1:]}"
    if hi:
        return f"< {hi[:-1]}" if lt is not None else f"<= {hi[:-1]}"
    return ""


def require_number(
    value: Any,
    key: str,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    what: str | None = None,
    example: str | None = None,
    hint: str | None = None,
) -> float:
    """`value` as a float if it is a finite number within the bounds given; else one line naming `key`.

    NaN and inf are refused everywhere: NaN fails every comparison, so a range check alone lets it through
    (a NaN depth cap masks every pixel and a run trains and scores nothing). `what` says the range in words
    where the bounds alone do not (`greater than dataset.min_depth (0.001)`); `example` is a valid setting,
    `hint` another fix, in words.
    """
    number = is_number(value)
    finite = number and math.isfinite(value)
    if finite and not (
        (gt is not None and value <= gt)
        or (ge is not None and value < ge)
        or (lt is not None and value >= lt)
        or (le is not None and value > le)
    ):
        return float(value)
    bounds = what or _range(gt, ge, lt, le)
    if number and not finite:
        wanted = f"a finite number {bounds}".rstrip()
    elif what is not None or bounds.startswith("in "):
        wanted = bounds
    else:
        wanted = f"a number {bounds}".rstrip()
    fix = f" (e.g. {key}={example})" if example is not None else f" ({hint})" if hint else ""
    raise CreamError(f"{key} must be {wanted}, got {value!r}{fix}")
