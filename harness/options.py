"""Values the commands take from the command line, parsed in one place.

``parse_sets`` reads ``--set NAME=VALUE`` items for TruckCab (``k5=120e3``) and for
CabController (``controller.c_sky=10e3``); the commands differ only in the
names they know and the prefix.  ``number`` and ``SPEED_KMH`` are the argparse types of the
numeric options (``--speed-kmh``, ``--duration`` ...); the explore page checks its typed speed
with ``SPEED_KMH`` too, so it gives the command line's message (``option_message``).
"""
from __future__ import annotations

import argparse
import math
from typing import Collection, Dict, List, Mapping, Sequence, Tuple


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


def check_set_ranges(sets: Mapping[str, float]) -> None:
    """Each ``--set NAME=VALUE`` within its parameter's range (truckcab_model.PARAMS, the FMU's
    min/max); raises ValueError naming the item, the range and what the parameter is."""
    from fmu_src import truckcab_model as tm
    for name, value in sets.items():
        try:
            tm.check_ranges({name: value})
        except tm.ParameterError:
            spec = tm.PARAM_BY_NAME[name]
            raise ValueError(f"--set {name}={value:g}: {name} = {value!r} {spec.unit} is out of range: must be "
                             f"{spec.range_text()} ({spec.description.lower()})") from None


def number(lo: float = -math.inf, hi: float = math.inf, lo_open: bool = False, integer: bool = False):
    """argparse type: a finite number (an integer if ``integer``) in [lo, hi] ((lo, hi] if lo_open)."""
    kind = "an integer" if integer else "a number"
    fmt = "{}" if integer else "{:g}"
    parts = ([f"{'>' if lo_open else '>='} {fmt.format(lo)}"] if lo > -math.inf else []) + \
        ([f"<= {fmt.format(hi)}"] if hi < math.inf else [])
    rule = f"{kind} {' and '.join(parts)}" if parts else f"{kind}, finite"

    def parse(text: str):
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text}: not {kind}, must be {rule}") from None
        ok = math.isfinite(value) and (value > lo if lo_open else value >= lo) and value <= hi
        if not ok:
            raise argparse.ArgumentTypeError(f"{text}: must be {rule}")
        return value
    parse.__name__ = "number"
    return parse


def SPEED_KMH(text: str):
    """argparse type of --speed-kmh: the FMU's speed range, in km/h (the model is imported only here)."""
    from fmu_src import truckcab_model as tm
    return number(3.6 * tm.PARAM_BY_NAME["speed"].lower, 3.6 * tm.PARAM_BY_NAME["speed"].upper)(text)


SPEED_KMH.__name__ = "number"


def option_message(option: str, exc: argparse.ArgumentTypeError) -> str:
    """The command line's one-line message for a value its argparse type refused
    ('--speed-kmh 500: must be a number >= 1.8 and <= 180'; cli._Parser.error's form)."""
    return f"{option} {exc}"
