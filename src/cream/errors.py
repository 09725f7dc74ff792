"""One exception type for user-facing errors, and the one-line reporting every entry script uses."""

from __future__ import annotations

import functools
import re
import sys
from collections.abc import Callable
from typing import TypeVar

F = TypeVar("F", bound=Callable)


class CreamError(Exception):
    """A problem the user can fix: the message names the file, key or line, and the fix."""


def exit_on_error(fn: F) -> F:
    """Turn a CreamError (also when wrapped by a library) into one line on stderr and exit code 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except CreamError as err:
            _die(err)
        except Exception as err:  # a library re-raised ours inside its own exception
            if type(err).__name__ == "ProcessRaisedException" and "CreamError: " in str(err):
                _die(err)
            cause = err
            while cause is not None and not isinstance(cause, CreamError):
                cause = cause.__cause__ or cause.__context__
            if cause is None:
                raise
            _die(cause)

    return wrapper  # type: ignore[return-value]


def one_line(err: BaseException) -> str:
    """The message itself: a CreamError re-raised from a DataLoader worker carries the worker's traceback."""
    text = str(err).strip()
    rank = re.search(r"-- Process (\d+) terminated with the following error", text)
    if rank and "CreamError: " in text:  # raised in one DDP rank and re-raised by torch.multiprocessing
        return f"rank {rank.group(1)}: " + text.rsplit("CreamError: ", 1)[1].strip().splitlines()[0]
    if text.startswith("Caught ") and "Traceback" in text:
        last = text.splitlines()[-1]
        text = last.split(": ", 1)[1] if ": " in last else last
    return text.splitlines()[0] if text else type(err).__name__


def _die(err: BaseException) -> None:
    print(f"error: {one_line(err)}", file=sys.stderr, flush=True)
    sys.exit(2)
