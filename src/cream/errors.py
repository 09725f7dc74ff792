"""One exception type for user-facing errors, and the one-line reporting every entry script uses."""

from __future__ import annotations

import errno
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
            cause = cause_of(err, CreamError)
            if cause is None:
                failed = cause_of(err, OSError)
                if failed is None or failed.errno not in WRITE_ERRNOS:
                    raise
                cause = CreamError(os_error_line(failed))
            _die(cause)

    return wrapper  # type: ignore[return-value]


# OSErrors of a folder or disk the user can fix (a full disk, a read-only folder, a file where a folder should
# be): at the task boundary these become one line naming the path, instead of a traceback.
NO_SPACE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})
WRITE_ERRNOS = NO_SPACE_ERRNOS | {errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOTDIR, errno.EISDIR}
RESULTS = "set paths.log_dir=<folder>, or out_dir/output where the command has one"


def os_error_text(err: OSError) -> str:
    """The errno text and its name, e.g. 'No space left on device (ENOSPC)'."""
    code = errno.errorcode.get(err.errno or 0)
    text = err.strerror or str(err) or type(err).__name__
    return f"{text} ({code})" if code else text


def os_error_fix(err: OSError) -> str:
    if err.errno in NO_SPACE_ERRNOS:
        return "free space on that disk or write to another one"
    if err.errno == errno.EROFS:
        return "that file system is read-only: write elsewhere"
    return "fix the folder (its permissions, or a file where a folder should be) or use another one"


def cannot_write(path: object, err: OSError, where: str = RESULTS) -> CreamError:
    """The one-line error for a failed write of `path`: what failed, errno, and where else to write."""
    return CreamError(f"cannot write {path}: {os_error_text(err)}; {os_error_fix(err)} ({where})")


def os_error_line(err: OSError) -> str:
    """One line for a file-system OSError that reached the task boundary (see WRITE_ERRNOS)."""
    verb = "cannot write" if err.errno in NO_SPACE_ERRNOS | {errno.EROFS} else "cannot access"
    path = f" {err.filename}" if err.filename else ""
    where = "paths.log_dir=<folder> for results, paths.data_dir=<folder> for data and caches"
    return f"{verb}{path}: {os_error_text(err)}; {os_error_fix(err)} ({where})"


def cause_of(err: BaseException, kind: type) -> BaseException | None:
    """err or the first exception of that kind in its cause/context chain."""
    cause: BaseException | None = err
    while cause is not None and not isinstance(cause, kind):
        cause = cause.__cause__ or cause.__context__
    return cause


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
