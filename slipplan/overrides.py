"""One rule for overrides, and where each effective setting came from.

The rule, the same in every command and in the API: a value given on the command line
(``plan --friction-margin 1.2``, ``batch --friction-margin 1.2``) or as a keyword
(``slipplan.plan(problem, friction_margin=1.2)``) **replaces** the file's value, whether
it is larger or smaller; nothing is combined, nothing is silently kept. What replaced
what is not silent either: a plan knows the source of every effective ``[plan]``
setting (:func:`setting_sources`), its summary line names the friction margin's, and its
``--json`` record and the batch summary carry them.

Sources, in the order they are looked for:

- ``"command line"`` / ``"override"``: given to the command (the CLI's label) or to
  :func:`slipplan.plan` (the API's);
- ``"file"``: the problem file sets the key;
- ``"problem"``: set on the :class:`~slipplan.problem.Problem` in Python
  (:meth:`~slipplan.problem.Problem.with_plan`) to a value other than the default;
- ``"default"``: the declared default.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from typing import Any

from slipplan.settings import Settings, specs

__all__ = ["OVERRIDE", "COMMAND_LINE", "setting_sources", "relabel"]

#: The source of a value given to :func:`slipplan.plan` as a keyword.
OVERRIDE = "override"
#: The source of a value given on the command line (the CLI relabels OVERRIDE).
COMMAND_LINE = "command line"


def setting_sources(
    settings: Settings, file_keys: Iterable[str], given: Iterable[str]
) -> dict[str, str]:
    """The source of every declared field of ``settings`` (see the module docstring).

    Parameters
    ----------
    settings : Settings
        The effective settings (a ``[plan]`` table after the overrides).
    file_keys : iterable of str
        The dotted keys the problem file set (``"plan.friction_margin"``).
    given : iterable of str
        The fields given as overrides.
    """
    table = getattr(type(settings), "TABLE", "")
    in_file = set(file_keys)
    overridden = set(given)
    defaults = {f.name: f.default for f in dataclasses.fields(settings)}
    out = {}
    for name in specs(settings):
        if name in overridden:
            out[name] = OVERRIDE
        elif f"{table}.{name}" in in_file:
            out[name] = "file"
        elif getattr(settings, name) != defaults.get(name):
            out[name] = "problem"
        else:
            out[name] = "default"
    return out


def relabel(sources: Mapping[str, Any], label: str = COMMAND_LINE) -> dict[str, Any]:
    """``sources`` with :data:`OVERRIDE` read as ``label`` (what the CLI reports)."""
    return {k: (label if v == OVERRIDE else v) for k, v in sources.items()}
