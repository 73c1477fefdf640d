"""Values the commands take from the command line, parsed in one place.

``parse_sets`` reads ``--set NAME=VALUE`` items for TruckCab (``k5=120e3``) and for
CabController (``controller.c_sky=10e3``); the commands differ only in the
names they know and the prefix.
"""
from __future__ import annotations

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
