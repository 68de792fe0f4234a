"""Writing output files all-or-nothing.

Every file is first written under a temporary name in its target directory; only when
all of them have been written are they renamed into place. A failure therefore never
leaves a half-written or partial set of outputs behind.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

from slipplan.errors import ProblemError

__all__ = ["write_all", "write_text", "text_writer"]

Writer = Callable[[str], None]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_all(outputs: Sequence[tuple[str | Path, Writer]]) -> None:
    """Write several files atomically as a set.

    Parameters
    ----------
    outputs : sequence of (path, writer)
        ``writer(tmp_path)`` writes the whole file at ``tmp_path``.

    Raises
    ------
    ProblemError
        When a file cannot be written (a missing directory, no permission, a full
        disk, ...): the message names the path the caller gave, never the temporary
        file, and nothing is left behind.
    """
    staged: list[tuple[str, Path]] = []
    mode = 0o666 & ~_umask()
    current: Path | None = None
    try:
        for path, writer in outputs:
            path = current = Path(path)
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
            os.close(fd)
            staged.append((tmp, path))
            writer(tmp)
            os.chmod(tmp, mode)
        for tmp, path in staged:
            current = path
            os.replace(tmp, path)
    except OSError as err:
        reason = err.strerror or str(err) or type(err).__name__
        if isinstance(err, FileNotFoundError) and current is not None and not (
            current.parent.is_dir()
        ):
            reason = f"the directory {str(current.parent)!r} does not exist"
        raise ProblemError(f"cannot write {str(current)!r}: {reason}") from err
    finally:
        for tmp, _ in staged:
            if os.path.exists(tmp):
                os.unlink(tmp)


def text_writer(text: str) -> Writer:
    """A writer (for :func:`write_all`) of ``text`` as UTF-8, no newline translation."""

    def writer(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)

    return writer


def write_text(path: str | Path, text: str) -> None:
    """Write a text file atomically (UTF-8, no newline translation)."""
    write_all([(path, text_writer(text))])
