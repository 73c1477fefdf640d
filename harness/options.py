"""Values the commands take from the command line, parsed in one place.

``parse_sets`` reads ``--set NAME=VALUE`` items for TruckCab (``k5=120e3``) and for
CabController (``controller.c_sky=10e3``); the commands differ only in the
names they know and the prefix.  ``number``, ``SPEED_KMH`` and ``SEED`` are the argparse types of the
numeric options (``--speed-kmh``, ``--duration`` ...); the explore page checks its typed speed
with ``SPEED_KMH`` too, so it gives the command line's message (``option_message``).
``OneLineParser`` is the argument parser of `truckcab` and of every `python -m harness...` tool
(one-line usage errors).
"""
from __future__ import annotations

import argparse
import math
from typing import Collection, Dict, List, Mapping, Sequence, Tuple

from harness.errors import BadOption, OutOfRange


def parse_sets(items: Sequence[str], known: Collection[str], prefix: str = "", what: str = "parameter",
               example: str = "k5=120e3") -> Dict[str, float]:
    """{name: float} from ``[prefix]NAME=VALUE`` items (the prefix taken off the name).

    Raises BadOption naming the item and the fix: no '=', an unknown name (the known
    ones listed), a value that is not a number."""
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep:
            raise BadOption(f"--set {item!r}: use {prefix}NAME=VALUE, e.g. --set {prefix}{example}")
        key = name[len(prefix):] if prefix and name.startswith(prefix) else name
        if key not in known:
            raise BadOption(f"--set {prefix}{key}: unknown {what}; known: {', '.join(known)}")
        try:
            out[key] = float(value)
        except ValueError:
            raise BadOption(f"--set {prefix}{key}={value!r}: not a number") from None
    return out


def split_sets(items: Sequence[str], prefix: str) -> Tuple[List[str], List[str]]:
    """The ``--set`` items whose name starts with ``prefix``, and the rest (order kept)."""
    mine, rest = [], []
    for item in items or []:
        (mine if item.partition("=")[0].strip().startswith(prefix) else rest).append(item)
    return mine, rest


def check_set_ranges(sets: Mapping[str, float]) -> None:
    """Each ``--set NAME=VALUE`` within its parameter's range (truckcab_model.PARAMS, the FMU's
    min/max); raises OutOfRange naming the item, the range and what the parameter is."""
    from fmu_src import truckcab_model as tm
    for name, value in sets.items():
        try:
            tm.check_ranges({name: value})
        except tm.ParameterError:
            spec = tm.PARAM_BY_NAME[name]
            raise OutOfRange(f"--set {name}={value:g}: {name} = {value!r} {spec.unit} is out of range: must be "
                             f"{spec.range_text()} ({spec.description.lower()})") from None


class OneLineParser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage block): 'PROG: error: --seed -1: must be ...', exit 2.
    `truckcab` and every `python -m harness...` tool parse with it."""

    def error(self, message):
        # "argument --seed: -1: must be ..." -> "--seed -1: must be ..."
        opt, sep, rest = message.partition(": ")
        if sep and opt.startswith("argument "):
            message = f"{opt[len('argument '):].split('/')[0]} {rest}"
        self.exit(2, f"{self.prog}: error: {message}\n")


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

SEED = number(0, 2 ** 32 - 1, integer=True)       # a random road's seed in the harness (numpy takes >= 0)
FMU_SEED = number(0, 2 ** 31 - 1, integer=True)   # RoadProfile.fmu's seed: an fmi2Integer (32-bit signed)


def option_message(option: str, exc: argparse.ArgumentTypeError) -> str:
    """The command line's one-line message for a value its argparse type refused
    ('--speed-kmh 500: must be a number >= 1.8 and <= 180'; cli._Parser.error's form)."""
    return f"{option} {exc}"


MIN_WINDOW = 1.0     # s of record the metrics need: the MTVV's 1 s running rms, a spectrum's bins


def ride_settle(duration: float, step: float, settle, random_road: bool) -> float:
    """The settling time `truckcab ride` leaves out of the metrics: ``settle`` (--settle; None:
    5 s on a random road, 0 on an event), checked against ``duration`` (--duration) and the
    record the metrics need (MIN_WINDOW).  BadOption with the command line's message.

    `truckcab ride` (cli._settle) and the explore page's ride both call it."""
    given = settle is not None
    if not given:                # a random road starts with a transient; an event is the whole point
        settle = 5.0 if random_road else 0.0
        if settle >= duration - 2 * step:
            raise BadOption(f"--duration {duration:g}: a random road's first {settle:g} s are left out of "
                            f"the metrics (its transient): use --duration > {settle + 2 * step:g} or give --settle")
    elif settle >= duration - 2 * step:
        raise BadOption(f"--settle {settle:g}: must be shorter than --duration {duration:g} "
                        "(by at least two steps)")
    left = duration - settle
    if left >= MIN_WINDOW:
        return settle
    if not given or settle == 0.0:
        raise BadOption(f"--duration {duration:g}: the metrics need at least {MIN_WINDOW:g} s of record"
                        + (f" after the first {settle:g} s" if settle else "") +
                        f" (the MTVV's 1 s running rms): use --duration >= {settle + MIN_WINDOW:g}")
    raise BadOption(f"--settle {settle:g}: leaves {left:.3g} s of the {duration:g} s run for the metrics, "
                    f"they need at least {MIN_WINDOW:g} s: use --settle <= {duration - MIN_WINDOW:g} "
                    "or a longer --duration")

