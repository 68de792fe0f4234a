"""Exceptions of slipplan.

Every failure a user can cause raises a subclass of :class:`SlipplanError`, so a
caller can catch one type; each also subclasses the matching built-in type, as
python-control does, so ``except ValueError`` keeps working.
"""

from __future__ import annotations

__all__ = [
    "printable",
    "shorten",
    "SlipplanError",
    "ProblemError",
    "CourseError",
    "InfeasibleError",
    "SolverError",
]


def printable(text: str) -> str:
    """``text`` with control characters escaped, so that an error stays on one line.

    File names and keys come from the user (a key may contain a newline in TOML); they
    are printed with ``\\n``, ``\\t``, ``\\x1b`` ... instead of the raw characters.
    """
    text = str(text)
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii")
                   for c in text)


#: Longest message of a ProblemError, characters: a value quoted in it (a list of a
#: hundred thousand points) is cut in the middle.
MAX_MESSAGE = 2000


def shorten(text: str, limit: int = MAX_MESSAGE) -> str:
    """``text`` cut to about ``limit`` characters, with ``" ... "`` where it was cut."""
    if len(text) <= limit:
        return text
    tail = limit // 5
    return f"{text[:limit - tail - 5]} ... {text[-tail:]}"


class SlipplanError(Exception):
    """Base class of every error raised by slipplan."""


class ProblemError(SlipplanError, ValueError):
    """A problem file or problem description is invalid.

    The message names the file (when there is one), the key path (for example
    ``objects[1].mu_static``) and the offending value.

    Parameters
    ----------
    message : str
        What is wrong and what to change.
    source : str, optional
        The file the value came from.
    key : str, optional
        The key path of the bad value.
    """

    def __init__(self, message: str, source: str | None = None, key: str | None = None):
        self.source = source
        self.key = key
        self.detail = message
        prefix = ""
        if source:
            prefix += f"{printable(source)}: "
        if key:
            prefix += f"{printable(key)}: "
        super().__init__(prefix + shorten(printable(message)))


class CourseError(ProblemError):
    """A course cannot be built from the given geometry."""


class InfeasibleError(SlipplanError, RuntimeError):
    """No velocity profile satisfies every constraint.

    Parameters
    ----------
    message : str
        Human-readable reason, naming where along the course and which constraint.
    s : float, optional
        Arc length (m) where the problem first becomes infeasible.
    constraint : str, optional
        Label of the constraint responsible (for example ``"friction:cup"``).
    """

    def __init__(self, message: str, s: float | None = None, constraint: str | None = None):
        self.s = s
        self.constraint = constraint
        super().__init__(message)


class SolverError(SlipplanError, RuntimeError):
    """A numerical solver failed on a problem that was not shown infeasible."""
