"""``key=value`` command-line arguments, as every ``quad-mj`` sub-command takes them."""

from __future__ import annotations


def parse_overrides(args: list[str]) -> tuple[dict[str, str], list[str]]:
    """Split ``key=value`` pairs from other arguments; a malformed pair raises ValueError."""
    pairs, rest = {}, []
    for arg in args:
        if "=" in arg and not arg.startswith("-"):
            key, value = arg.split("=", 1)
            if not key:
                raise ValueError(f"argument {arg!r}: expected key=value")
            pairs[key] = value
        else:
            rest.append(arg)
    return pairs, rest
