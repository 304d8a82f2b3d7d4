"""The arguments of every ``quad-mj`` sub-command: ``key=value`` pairs, flags and positionals.

A command declares its options once, as a :class:`Spec` of :class:`Option` entries; the same
declaration checks what the user typed (:meth:`Spec.parse`: unknown keys and values get the
close matches) and prints ``--help`` (:meth:`Spec.help`), so the two cannot drift apart.
"""

from __future__ import annotations

import dataclasses
import difflib
from typing import Any, Callable, Iterable


class UsageError(ValueError):
    """A command line that cannot be run: the message names the argument and the fix."""


def parse_overrides(args: list[str]) -> tuple[dict[str, str], list[str]]:
    """Split ``key=value`` pairs from other arguments; a malformed pair raises ValueError."""
    pairs, rest = {}, []
    for arg in args:
        if "=" in arg and not arg.startswith("-"):
            key, value = arg.split("=", 1)
            if not key:
                raise UsageError(f"argument {arg!r}: expected key=value")
            pairs[key] = value
        else:
            rest.append(arg)
    return pairs, rest


def close_matches(word: str, known: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the known words closest to ``word``, or an empty string."""
    near = difflib.get_close_matches(word, list(known), n=3, cutoff=0.6)
    if not near:
        return ""
    return " (did you mean " + " or ".join(repr(w) for w in near) + "?)"


def boolean(raw: str) -> bool:
    """``true``/``false`` (also yes/no, on/off, 1/0) as a bool."""
    value = str(raw).strip().lower()
    if value in ("true", "yes", "on", "1"):
        return True
    if value in ("false", "no", "off", "0"):
        return False
    raise ValueError(f"expected true or false, got {raw!r}")


def _convert(kind: Callable, raw: str):
    if kind is int:
        try:
            return int(raw)
        except ValueError:
            raise ValueError(f"expected an integer, got {raw!r}") from None
    if kind is float:
        try:
            return float(raw)
        except ValueError:
            raise ValueError(f"expected a number, got {raw!r}") from None
    return kind(raw)


@dataclasses.dataclass(frozen=True)
class Option:
    """One ``key=value`` option: its default, what it means, and what values it takes."""

    name: str
    help: str
    default: Any = None
    kind: Callable = str
    choices: tuple[str, ...] = ()
    minimum: float | None = None
    default_text: str | None = None
    """How ``--help`` shows the default when it depends on other options."""

    def convert(self, raw: str):
        if self.choices and raw not in self.choices:
            raise UsageError(f"unknown {self.name} {raw!r}; known: {', '.join(self.choices)}"
                             f"{close_matches(raw, self.choices)}")
        try:
            value = _convert(self.kind, raw)
        except ValueError as err:
            raise UsageError(f"{self.name}: {err}") from None
        if self.minimum is not None and value < self.minimum:
            raise UsageError(f"{self.name} must be at least {self.minimum:g}, got {raw}")
        return value

    def shown_default(self) -> str:
        if self.default_text is not None:
            return self.default_text
        if self.default is None:
            return "not set"
        if isinstance(self.default, bool):
            return str(self.default).lower()
        return str(self.default)


@dataclasses.dataclass(frozen=True)
class Flag:
    """A ``--flag`` (with its short form, if any)."""

    name: str
    help: str
    short: str | None = None


@dataclasses.dataclass(frozen=True)
class Spec:
    """What a command accepts; :meth:`parse` checks a command line against it and :meth:`help`
    prints it."""

    command: str
    summary: str
    options: tuple[Option, ...] = ()
    examples: tuple[str, ...] = ()
    positionals: str = ""
    """The usage name of the positional arguments (``FILE.rrd``, ``RUN_DIR...``); empty: none."""
    flags: tuple[Flag, ...] = ()
    description: str = ""
    open_options: str = ""
    """Set when the command takes keys beyond :attr:`options` (``quad-mj train`` takes every
    config key): what they are, for ``--help``; they are then checked by :attr:`check_extra`."""
    check_extra: Callable[[dict], None] | None = None
    """Checks the keys beyond :attr:`options` (UsageError for an unknown one), for :meth:`parse`."""

    def usage(self) -> str:
        parts = [f"quad-mj {self.command}"]
        parts += [f"[{f.name}]" for f in self.flags]
        if self.options or self.open_options:
            parts.append("[key=value ...]")
        if self.positionals:
            parts.append(self.positionals)
        return "usage: " + " ".join(parts)

    def help(self) -> str:
        lines = [self.usage(), "", self.summary]
        if self.description:
            lines += ["", self.description.strip("\n")]
        if self.options:
            width = max(len(o.name) for o in self.options) + 2
            lines += ["", "options (key=value):"]
            for o in self.options:
                values = f" [{'|'.join(o.choices)}]" if o.choices else ""
                lines.append(f"  {o.name:<{width}}{o.help}{values} (default: {o.shown_default()})")
        if self.open_options:
            lines += ["", self.open_options.strip("\n")]
        flags = self.flags + (Flag("--help", "show this message and exit", "-h"),)
        lines += ["", "flags:"]
        width = max(len(f.name) + (len(f.short) + 2 if f.short else 0) for f in flags) + 2
        for f in flags:
            name = f"{f.short}, {f.name}" if f.short else f.name
            lines.append(f"  {name:<{width}}{f.help}")
        if self.examples:
            lines += ["", "examples:"] + [f"  {e}" for e in self.examples]
        return "\n".join(lines)

    def known(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.options)

    def parse(self, argv: list[str]) -> "Parsed":
        """The typed options (defaults filled in), the flags given and the positionals of ``argv``;
        :class:`UsageError` for an unknown key, flag or value, with the close matches."""
        pairs, rest = parse_overrides(list(argv))
        by_name = {o.name: o for o in self.options}
        values, given = {o.name: o.default for o in self.options}, set()
        for key, raw in pairs.items():
            option = by_name.get(key)
            if option is None:
                if self.open_options:
                    continue
                raise UsageError(f"unknown option {key!r} for quad-mj {self.command}{close_matches(key, by_name)}; "
                                 f"`quad-mj {self.command} --help` lists them")
            values[key] = option.convert(raw)
            given.add(key)
        flags, positionals = set(), []
        by_flag = {f.name: f for f in self.flags} | {f.short: f for f in self.flags if f.short}
        for arg in rest:
            if arg.startswith("-"):
                flag = by_flag.get(arg.split("=", 1)[0])
                if flag is None:
                    raise UsageError(f"unknown flag {arg!r} for quad-mj {self.command}"
                                     f"{close_matches(arg, [f.name for f in self.flags])}; "
                                     f"`quad-mj {self.command} --help` lists them")
                flags.add(flag.name)
            elif self.positionals:
                positionals.append(arg)
            else:
                raise UsageError(f"unexpected argument {arg!r} for quad-mj {self.command}: options are key=value "
                                 f"(`quad-mj {self.command} --help`)")
        extra = {k: v for k, v in pairs.items() if k not in by_name}
        if extra and self.check_extra is not None:
            self.check_extra(extra)
        return Parsed(values, frozenset(given), frozenset(flags), tuple(positionals), extra)


@dataclasses.dataclass(frozen=True)
class Parsed:
    """A checked command line."""

    values: dict
    given: frozenset
    flags: frozenset
    positionals: tuple
    extra: dict
    """``key=value`` pairs outside the spec's options (only for a spec with ``open_options``)."""

    def __getitem__(self, key: str):
        return self.values[key]
