"""Declared settings: one declaration per field, from which everything else is derived.

A settings type is a frozen dataclass whose fields are declared with :func:`setting`:
the default, the unit, the allowed range or choices and a one-line description stand
next to the field, once. From that declaration

- the constructor checks every value (:class:`Settings` ``__post_init__``): a bad value
  raises :class:`~slipplan.errors.ProblemError` naming the field, the value and the unit;
- the problem-file loader reads the TOML table (:meth:`Settings.from_table`), with
  unknown keys refused (and the closest known key suggested);
- API overrides go through :meth:`Settings.replace` (``None`` restores a field's
  default, so ``stop_time=None`` clears a file's setting);
- the command line's options and their help text are generated
  (:func:`add_arguments`), and so is the reference table of the README
  (:func:`reference_rows`).

This follows Ruckig's ``InputParameter::validate()`` and pydantic-style field
declarations: a rule cannot drift between the loader, the API and the CLI, because it
is written in one place.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import difflib
import functools
import math
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

from slipplan.errors import ProblemError

__all__ = [
    "Spec",
    "Settings",
    "setting",
    "specs",
    "add_arguments",
    "overrides_from_args",
    "reference_rows",
    "closest",
    "unknown_key_message",
    "read_table",
    "check_value",
]

S = TypeVar("S", bound="Settings")

#: The kinds of value a setting can hold.
KINDS = ("float", "int", "bool", "str", "point", "points", "tables", "scales")


def closest(name: str, known: Iterable[str]) -> str | None:
    """The known name closest to ``name`` (a likely typo), or None."""
    match = difflib.get_close_matches(str(name), list(known), n=1, cutoff=0.6)
    return match[0] if match else None


def unknown_key_message(name: str, known: Iterable[str]) -> str:
    """``"unknown key (did you mean 'mu_static'? known keys: ...)"``."""
    known = sorted(known)
    near = closest(name, known)
    hint = f"did you mean {near!r}? " if near else ""
    return f"unknown key ({hint}known keys: {', '.join(known)})"


@dataclass(frozen=True)
class Spec:
    """The declaration of one setting (see :func:`setting`).

    Attributes
    ----------
    kind : str
        One of :data:`KINDS` (``"scales"``: a number, or a table of numbers by name,
        each within the bounds; the names are checked where they are known).
    unit : str
        SI unit of the value (``"m"``, ``"m/s^2"``, ``"s"``, ...), ``"-"`` when
        dimensionless, ``""`` for strings and booleans.
    doc : str
        One line: what the setting does.
    ge, gt, le, lt : float or None
        Bounds of a number (inclusive ``ge``/``le``, exclusive ``gt``/``lt``), or of
        each coordinate of a point.
    ne : float or None
        A value the number must not take (a radius of 0).
    abs_ge : float or None
        A bound on the magnitude: ``|x| >= abs_ge`` (a signed radius).
    choices : tuple of str or callable
        Allowed strings; a callable returning them when they come from a registry.
    nullable : bool
        Whether ``None`` is a value (meaning "unset" or "automatic", as ``doc`` says).
    allow_inf : bool
        Whether ``+inf`` is a value (an unlimited limit). A problem file omits the key
        instead; only the API passes ``inf``.
    min_items : int
        Fewest items of a ``points`` or ``tables`` value.
    max_items : int or None
        Most items of a ``points`` or ``tables`` value (checked before the items are).
    cli : bool
        Whether the command line offers the setting as an option.
    applies_to : str or None
        The controller or backend the setting belongs to, if only one.
    required : bool
        A problem file must give it.
    default : object
        The default, for declarations that are not dataclass fields (course parameters).
    words : tuple of str
        Strings a number setting also takes (``"auto"``: a value derived elsewhere).
    """

    kind: str
    unit: str = ""
    doc: str = ""
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    ne: float | None = None
    abs_ge: float | None = None
    choices: tuple[str, ...] | Callable[[], Sequence[str]] = ()
    nullable: bool = False
    allow_inf: bool = False
    min_items: int = 1
    max_items: int | None = None
    cli: bool = False
    applies_to: str | None = None
    required: bool = False
    default: Any = None
    words: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in KINDS:  # pragma: no cover - a declaration error
            raise ValueError(f"unknown setting kind {self.kind!r}")

    # ---------------------------------------------------------------- descriptions
    def allowed(self) -> tuple[str, ...]:
        """The allowed strings (resolving a registry)."""
        return tuple(self.choices() if callable(self.choices) else self.choices)

    def range_text(self) -> str:
        """The allowed range in words, for example ``"> 0 and <= 1e4"``."""
        parts = []
        for op, bound in (
            (">=", self.ge), (">", self.gt), ("<=", self.le), ("<", self.lt), ("!=", self.ne)
        ):
            if bound is not None:
                parts.append(f"{op} {bound}" if isinstance(bound, int) else f"{op} {bound:g}")
        if self.abs_ge is not None:
            parts.append(f"magnitude >= {self.abs_ge:g}")
        if self.kind == "str" and self.allowed():
            return "one of " + ", ".join(map(repr, self.allowed()))
        text = " and ".join(parts)
        for word in self.words:
            text += f" or {word!r}"
        return text

    def _unit_suffix(self) -> str:
        if self.unit in ("", None):
            return ""
        return " (dimensionless)" if self.unit == "-" else f" ({self.unit})"

    # ---------------------------------------------------------------- checking
    def check(self, value: Any, key: str) -> Any:
        """Return ``value`` checked and normalised, or raise ProblemError naming ``key``."""
        if value is None:
            if self.nullable:
                return None
            raise ProblemError(f"must be set{self._unit_suffix()}, got None", key=key)
        if isinstance(value, str) and value in self.words:
            return value
        kind = self.kind
        if kind == "float":
            return self._number(value, key, integer=False)
        if kind == "int":
            return self._number(value, key, integer=True)
        if kind == "scales":
            return self._scales(value, key)
        if kind == "bool":
            if not isinstance(value, bool):
                raise ProblemError(f"expected true or false, got {value!r}", key=key)
            return value
        if kind == "str":
            if not isinstance(value, str):
                raise ProblemError(f"expected a string, got {value!r}", key=key)
            allowed = self.allowed()
            if allowed and value not in allowed:
                near = closest(value, allowed)
                hint = f" (did you mean {near!r}?)" if near else ""
                raise ProblemError(
                    f"must be one of {', '.join(map(repr, allowed))}, got {value!r}{hint}",
                    key=key,
                )
            return value
        if kind == "point":
            return self._pair(value, key)
        if kind == "tables":
            if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
                raise ProblemError(f"expected an array of tables, got {value!r}", key=key)
            if len(value) < self.min_items:
                raise ProblemError(
                    f"needs at least {self.min_items} entries, got {len(value)}", key=key
                )
            self._count(len(value), key, "entries")
            return list(value)
        # points
        if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Iterable):
            raise ProblemError(f"expected a list of [x, y] pairs, got {value!r}", key=key)
        if isinstance(value, Sequence):
            self._count(len(value), key, "points")
        pts = tuple(self._pair(p, f"{key}[{i}]") for i, p in enumerate(value))
        if len(pts) < self.min_items:
            raise ProblemError(
                f"needs at least {self.min_items} points, got {len(pts)}", key=key
            )
        self._count(len(pts), key, "points")
        return pts

    def _scales(self, value: Any, key: str) -> float | dict[str, float]:
        if isinstance(value, Mapping):
            out = {}
            for name, number in value.items():
                if not isinstance(name, str):
                    raise ProblemError(f"expected names as keys, got {name!r}", key=key)
                out[name] = self._number(number, f"{key}.{name}", integer=False)
            return out
        if isinstance(value, bool) or not _is_number(value):
            raise ProblemError(
                f"expected a number or a table of numbers by name{self._unit_suffix()}, "
                f"got {value!r}",
                key=key,
            )
        return self._number(value, key, integer=False)

    def _count(self, n: int, key: str, what: str) -> None:
        if self.max_items is not None and n > self.max_items:
            raise ProblemError(f"must have at most {self.max_items} {what}, got {n}", key=key)

    def _number(self, value: Any, key: str, integer: bool) -> float | int:
        if isinstance(value, bool) or not _is_number(value):
            what = "an integer" if integer else "a number"
            raise ProblemError(f"expected {what}{self._unit_suffix()}, got {value!r}", key=key)
        if integer:
            if isinstance(value, float) or (hasattr(value, "is_integer") and not _is_int(value)):
                raise ProblemError(
                    f"expected an integer{self._unit_suffix()}, got {value!r}", key=key
                )
            number: float | int = int(value)
        else:
            number = float(value)
            if math.isnan(number) or (math.isinf(number) and not (self.allow_inf and number > 0)):
                rng = self.range_text()
                raise ProblemError(
                    f"must be a finite number{' ' + rng if rng else ''}{self._unit_suffix()}, "
                    f"got {value!r}",
                    key=key,
                )
        unlimited = self.allow_inf and number == math.inf  # an unset limit: no upper bound
        ok = unlimited or (
            (self.ge is None or number >= self.ge)
            and (self.gt is None or number > self.gt)
            and (self.le is None or number <= self.le)
            and (self.lt is None or number < self.lt)
            and (self.ne is None or number != self.ne)
            and (self.abs_ge is None or abs(number) >= self.abs_ge)
        )
        if not ok:
            raise ProblemError(
                f"must be {self.range_text()}{self._unit_suffix()}, got {value!r}", key=key
            )
        return number

    def _pair(self, value: Any, key: str) -> tuple[float, float]:
        try:
            items = list(value)
        except TypeError:
            items = None
        if items is None or isinstance(value, (str, bytes, Mapping)) or len(items) != 2:
            raise ProblemError(f"expected an [x, y] pair{self._unit_suffix()}, got {value!r}",
                               key=key)
        out = []
        for i, c in enumerate(items):
            if isinstance(c, bool) or not _is_number(c):
                raise ProblemError(f"expected numbers{self._unit_suffix()}, got {value!r}",
                                   key=key)
            c = float(c)
            if not math.isfinite(c):
                raise ProblemError(
                    f"must be finite numbers{self._unit_suffix()}, got {value!r}", key=key
                )
            ok = all(
                (b is None or test(c, b))
                for b, test in (
                    (self.ge, float.__ge__), (self.gt, float.__gt__),
                    (self.le, float.__le__), (self.lt, float.__lt__),
                )
            )
            if not ok:
                raise ProblemError(
                    f"must be {self.range_text()}{self._unit_suffix()}, got {c!r} in "
                    f"{value!r}",
                    key=f"{key}[{i}]",
                )
            out.append(c)
        return (out[0], out[1])


def _is_number(value: Any) -> bool:
    import numbers

    return isinstance(value, numbers.Real)


def _is_int(value: Any) -> bool:
    import numbers

    return isinstance(value, numbers.Integral)


def setting(
    default: Any,
    kind: str | None = None,
    *,
    unit: str = "",
    doc: str = "",
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    ne: float | None = None,
    abs_ge: float | None = None,
    choices: tuple[str, ...] | Callable[[], Sequence[str]] = (),
    nullable: bool | None = None,
    allow_inf: bool = False,
    min_items: int = 1,
    max_items: int | None = None,
    cli: bool = False,
    applies_to: str | None = None,
    required: bool = False,
    words: tuple[str, ...] = (),
) -> Any:
    """Declare a field of a :class:`Settings` dataclass.

    Parameters
    ----------
    default
        The default value; ``None`` makes the field nullable (unset or automatic).
        Ignored with ``required=True``.
    kind : str, optional
        One of :data:`KINDS`; inferred from ``default`` when it is a number, bool or str.
    unit, doc, ge, gt, le, lt, ne, abs_ge, choices, nullable, allow_inf, min_items, max_items, cli,
    applies_to
        See :class:`Spec`.
    required : bool
        The field has no default: a problem file must give it.

    Returns
    -------
    dataclasses.Field
    """
    if kind is None:
        if isinstance(default, bool):
            kind = "bool"
        elif isinstance(default, int):
            kind = "int"
        elif isinstance(default, float):
            kind = "float"
        elif isinstance(default, str):
            kind = "str"
        else:  # pragma: no cover - a declaration error
            raise ValueError("give the kind of a setting whose default is None")
    if nullable is None:
        nullable = default is None and not required
    spec = Spec(
        kind=kind, unit=unit, doc=doc, ge=ge, gt=gt, le=le, lt=lt, ne=ne, abs_ge=abs_ge,
        choices=choices,
        nullable=nullable, allow_inf=allow_inf, min_items=min_items, max_items=max_items, cli=cli,
        applies_to=applies_to, required=required, default=None if required else default,
        words=words,
    )
    meta = {"spec": spec}
    if required:
        return dataclasses.field(metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def specs(cls_or_obj: Any) -> dict[str, Spec]:
    """The declared settings of a settings type (or instance), by field name, in order."""
    cls = cls_or_obj if isinstance(cls_or_obj, type) else type(cls_or_obj)
    return dict(_specs_of(cls))


@functools.cache
def _specs_of(cls: type) -> tuple[tuple[str, Spec], ...]:
    # A type's fields do not change: read them once (plan() checks its keywords online).
    return tuple(
        (f.name, f.metadata["spec"]) for f in dataclasses.fields(cls) if "spec" in f.metadata
    )


def check_value(cls: type, name: str, value: Any) -> Any:
    """Check one value against field ``name`` of ``cls`` (key ``<table>.<name>``)."""
    spec = specs(cls)[name]
    return spec.check(value, _key(cls, name))


def _key(cls: Any, name: str) -> str:
    table = getattr(cls, "TABLE", "")
    return f"{table}.{name}" if table else name


def _default(cls: type, name: str) -> Any:
    f = {f.name: f for f in dataclasses.fields(cls)}[name]
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:  # pragma: no cover - unused today
        return f.default_factory()
    raise ProblemError("required setting cannot be reset", key=_key(cls, name))


class Settings:
    """Mixin of a frozen dataclass whose fields are declared with :func:`setting`.

    Subclasses set ``TABLE`` (the key prefix in messages, ``"plan"``, ``"tracking"``,
    ...), may list ``EXCLUSIVE`` pairs of fields of which at most one is set, and may
    override :meth:`check` for rules between fields.
    """

    TABLE: ClassVar[str] = ""
    EXCLUSIVE: ClassVar[tuple[tuple[str, str], ...]] = ()
    #: The error type raised for a bad value (a subclass of ProblemError).
    ERROR: ClassVar[type[ProblemError]] = ProblemError

    def __post_init__(self) -> None:
        self._validate(_specs_of(type(self)))

    def _validate(self, fields: tuple[tuple[str, Spec], ...]) -> None:
        """Check and normalise ``fields`` (name, spec pairs), then the rules between
        fields (``EXCLUSIVE``, :meth:`check`)."""
        try:
            for name, spec in fields:
                value = spec.check(getattr(self, name), _key(self, name))
                object.__setattr__(self, name, value)
            for a, b in self.EXCLUSIVE:
                if getattr(self, a) is not None and getattr(self, b) is not None:
                    raise ProblemError(
                        f"give at most one of {a} and {b} (got {getattr(self, a)!r} and "
                        f"{getattr(self, b)!r})",
                        key=_key(self, b),
                    )
            self.check()
        except ProblemError as err:
            if isinstance(err, self.ERROR):
                raise
            raise self.ERROR(err.detail, err.source, err.key) from None

    def check(self) -> None:
        """Rules between fields; raise ProblemError naming the field. Default: none."""

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_table(
        cls: type[S], data: Mapping[str, Any] | None, source: str | None = None,
        prefix: str | None = None, **extra: Any,
    ) -> S:
        """Build from a TOML table, refusing unknown keys.

        Parameters
        ----------
        data : mapping or None
            The table (``None``: an absent table, every default).
        source : str, optional
            The file, for error messages.
        prefix : str, optional
            Key path of the table (default ``TABLE``), for error messages.
        **extra
            Further constructor arguments that do not come from the file.
        """
        prefix = cls.TABLE if prefix is None else prefix
        values = read_table(data, specs(cls), source, prefix)
        try:
            return cls(**values, **extra)
        except ProblemError as err:
            raise _relocate(err, source, prefix, cls.TABLE) from None

    def replace(self: S, **overrides: Any) -> S:
        """A copy with some fields changed, checked like a file's values.

        ``None`` restores a field's default (so ``stop_time=None`` clears a file's
        value); setting one field of an ``EXCLUSIVE`` pair clears the other unless both
        are given.

        Raises
        ------
        ProblemError
            For an unknown field (naming the closest known one) or a bad value.
        """
        known = specs(self)
        for name in overrides:
            if name not in known:
                raise ProblemError(unknown_key_message(name, known), key=_key(self, name))
        values = {}
        for name, value in overrides.items():
            values[name] = _default(type(self), name) if value is None else value
        for a, b in self.EXCLUSIVE:
            for one, other in ((a, b), (b, a)):
                if values.get(one) is not None and other not in overrides:
                    values[other] = None
        # The other fields were checked when this instance was made and are immutable:
        # check only the changed ones, and the rules between fields (plan() replaces
        # settings on every call with overrides, online).
        new = copy.copy(self)
        for name, value in values.items():
            object.__setattr__(new, name, value)
        new._validate(tuple((name, known[name]) for name in values))
        return new

    def changed(self) -> dict[str, Any]:
        """The fields that differ from their defaults (for reports)."""
        out = {}
        for name in specs(self):
            try:
                default = _default(type(self), name)
            except ProblemError:
                default = dataclasses.MISSING
            if getattr(self, name) != default:
                out[name] = getattr(self, name)
        return out


def _relocate(err: ProblemError, source: str | None, prefix: str, table: str) -> ProblemError:
    """Re-issue a constructor's error with the file and the table's key path."""
    key = err.key or ""
    if table and key.startswith(table + "."):
        key = key[len(table) + 1:]
    elif table and key == table:
        key = ""
    if prefix:
        key = f"{prefix}.{key}" if key else prefix
    return type(err)(err.detail, source or err.source, key or None)


def read_table(
    data: Mapping[str, Any] | None, declared: Mapping[str, Spec], source: str | None,
    prefix: str,
) -> dict[str, Any]:
    """The values of a TOML table that are declared, checked; unknown keys refused.

    Values are checked with their :class:`Spec` (a problem file gives no ``inf``: it
    omits the key instead). Missing keys are left out; a missing ``required`` one is an
    error.
    """
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ProblemError(f"expected a table, got {data!r}", source, prefix or None)
    path = f"{prefix}." if prefix else ""
    for k in data:
        if k not in declared:
            raise ProblemError(unknown_key_message(k, declared), source, f"{path}{k}")
    out = {}
    for name, spec in declared.items():
        if spec.required and name not in data:
            raise ProblemError("required key is missing", source, f"{path}{name}")
    for name, value in data.items():
        spec = declared[name]
        if spec.kind == "float" and _is_number(value) and not isinstance(value, bool):
            if not math.isfinite(float(value)):
                rng = spec.range_text()
                raise ProblemError(
                    f"must be a finite number{' ' + rng if rng else ''}{spec._unit_suffix()}, "
                    f"got {value!r}",
                    source, f"{path}{name}",
                )
        try:
            out[name] = spec.check(value, f"{path}{name}")
        except ProblemError as err:
            raise ProblemError(err.detail, source, err.key) from None
    return out


# ---------------------------------------------------------------------------
# The command line and the documentation, generated from the declarations
# ---------------------------------------------------------------------------
def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def _help(spec: Spec, default: Any) -> str:
    parts = [spec.doc.rstrip(".")] if spec.doc else []
    if spec.unit and spec.unit != "-" and spec.kind != "int":
        parts.append(spec.unit)
    rng = spec.range_text()
    if rng and spec.kind != "str":
        parts.append(rng)
    text = ", ".join(parts)
    if default is not None and default is not dataclasses.MISSING:
        shown = "inf" if default == math.inf else default
        if isinstance(default, bool):
            shown = "on" if default else "off"
        text += f" (default: the file's value, else {shown})"
    else:
        text += " (default: the file's value)"
    return text.replace("%", "%%")


def _arg_type(spec: Spec, flag: str) -> Callable[[str], Any]:
    """An argparse type that parses text into the spec's kind and checks it."""

    def parse(text: str) -> Any:
        if text in spec.words:
            return text
        try:
            if spec.kind == "float":
                value: Any = float(text)
            elif spec.kind == "int":
                value = int(text)
            else:
                value = text
        except ValueError:
            what = "an integer" if spec.kind == "int" else "a number"
            raise argparse.ArgumentTypeError(
                f"expected {what}{spec._unit_suffix()}, got {text!r}"
            ) from None
        try:
            return spec.check(value, flag)
        except ProblemError as err:
            raise argparse.ArgumentTypeError(err.detail) from None

    return parse


def add_arguments(
    parser: argparse.ArgumentParser, cls: type, names: Iterable[str] | None = None,
    dest_prefix: str = "",
) -> None:
    """Add one command-line option per declared setting of ``cls`` marked ``cli``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
    cls : type
        A settings type.
    names : iterable of str, optional
        Only these fields (default: every field declared with ``cli=True``).
    dest_prefix : str
        Prefix of the argparse destinations (to keep two types' options apart).
    """
    declared = specs(cls)
    chosen = [n for n, s in declared.items() if s.cli] if names is None else list(names)
    for name in chosen:
        spec = declared[name]
        flag = _flag(name)
        try:
            default = _default(cls, name)
        except ProblemError:
            default = None
        kwargs: dict[str, Any] = {"dest": dest_prefix + name, "default": None,
                                  "help": _help(spec, default)}
        if spec.kind == "bool":
            kwargs["choices"] = ("on", "off")
            kwargs["type"] = str
        elif spec.kind == "str" and spec.allowed():
            kwargs["choices"] = spec.allowed()
        elif spec.kind in ("float", "int"):
            kwargs["type"] = _arg_type(spec, flag)
            kwargs["metavar"] = name.upper()
        parser.add_argument(flag, **kwargs)


def overrides_from_args(
    args: argparse.Namespace, cls: type, dest_prefix: str = ""
) -> dict[str, Any]:
    """The options of :func:`add_arguments` that were given, as settings overrides."""
    out = {}
    for name, spec in specs(cls).items():
        value = getattr(args, dest_prefix + name, None)
        if value is None:
            continue
        if spec.kind == "bool":
            value = value == "on"
        out[name] = value
    return out


def reference_rows(cls: type) -> Iterator[tuple[str, str, str, str, str]]:
    """``(key, unit, default, allowed, description)`` of every declared setting of ``cls``.

    For the README's reference tables (a test checks that they are current).
    """
    for name, spec in specs(cls).items():
        try:
            default = _default(cls, name)
        except ProblemError:
            shown = "required"
        else:
            shown = "unset" if default is None else (
                "inf" if default == math.inf else repr(default) if isinstance(default, str)
                else str(default).lower() if isinstance(default, bool) else f"{default:g}"
                if isinstance(default, float) else str(default)
            )
        unit = "" if spec.unit in ("", "-") else spec.unit
        yield (name, unit, shown, spec.range_text(), spec.doc)
