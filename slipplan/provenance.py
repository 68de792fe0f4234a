"""What produced an output: the slipplan version and the input file's path and SHA-256.

Every JSON document slipplan writes (``plan --json``, ``simulate --json``, ``compare
--json``, the batch summary) carries :func:`provenance` of its problem, so that a result
can be traced to the exact input and code that made it.
"""

from __future__ import annotations

import hashlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from slipplan.problem import Problem

__all__ = ["VERSION", "provenance", "sha256_of"]

#: The package version (the one place it is set; a test checks pyproject.toml agrees).
VERSION = "0.1.0"


def sha256_of(data: bytes) -> str:
    """Hex SHA-256 digest of ``data``."""
    return hashlib.sha256(data).hexdigest()


def provenance(problem: Problem | None) -> dict[str, Any]:
    """``slipplan_version``, ``input_path`` and ``input_sha256`` of an output.

    ``input_path`` is the path the problem was read from, as given (None for a problem
    built in Python); ``input_sha256`` the digest of that file's bytes as read.
    """
    return {
        "slipplan_version": VERSION,
        "input_path": None if problem is None else problem.source,
        "input_sha256": None if problem is None else problem.source_sha256,
    }
