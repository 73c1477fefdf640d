"""Values the commands take from the command line, parsed in one place.

``parse_sets`` reads ``--set NAME=VALUE`` items for TruckCab (``k5=120e3``) and for
CabController (``controller.c_sky=10e3``); the commands differ only in the
names they know and the prefix.
"""
from __future__ import annotations

from typing import Collection, Dict, List, Sequence, Tuple


def parse_sets(items: Sequence[str], known: Collection[str], prefix: str = "", what: str = "parameter",
               example: str = "k5=120e3") -> Dict[str, float]:
    """{name: float} from ``[prefix]NAME=VALUE`` items (the prefix taken off the name).

    Raises ValueError naming the item and the fix: no '=', an unknown name (the known
    ones listed), a value that is not a number."""
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep:
            raise ValueError(f"--set {item!r}: use {prefix}NAME=VALUE, e.g. --set {prefix}{example}")
        key = name[len(prefix):] if prefix and name.startswith(prefix) else name
        if key not in known:
            raise ValueError(f"--set {prefix}{key}: unknown {what}; known: {', '.join(known)}")
        try:
            out[key] = float(value)
        except ValueError:
            raise ValueError(f"--set {prefix}{key}={value!r}: not a number") from None
    return out


def split_sets(items: Sequence[str], prefix: str) -> Tuple[List[str], List[str]]:
    """The ``--set`` items whose name starts with ``prefix``, and the rest (order kept)."""
    mine, rest = [], []
    for item in items or []:
        (mine if item.partition("=")[0].strip().startswith(prefix) else rest).append(item)
    return mine, rest
