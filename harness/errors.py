"""The project's exceptions: what is the user's mistake and what is a bug.

A user's mistake (a bad option, a file that cannot be used, a value out of range, an
optional part or a build tool not installed) is one of the classes below; ``truckcab`` prints it as one
line naming the option, file or parameter and exits 2.  Every other exception reaching the
command line is a bug in TruckCab: one line saying so, the traceback, exit
``EXIT_INTERNAL``.

Each class also derives from the built-in exception a caller would catch without knowing
TruckCab (``ValueError``, ``OSError``, ``ImportError``), so ``except ValueError`` keeps
working for scripts written before these classes existed.

Importing this module imports no numpy (`truckcab --help` and the option types use it): the
fmu_src classes below (and the tuples holding them) are imported on first use.
"""

from __future__ import annotations

import importlib

EXIT_USER = 2          # a user's mistake (argparse's own code for a usage error)
EXIT_INTERNAL = 70     # a bug (EX_SOFTWARE of sysexits.h)


class UserError(Exception):
    """A mistake of the user's: the message alone (one line) says what to change."""


class BadOption(UserError, ValueError):
    """An option, or a combination of options, that a command cannot take."""


class OutOfRange(UserError, ValueError):
    """A number outside its allowed range; the message names it and the range."""


class BadFile(UserError, ValueError):
    """A file the user named (road CSV, study file, FMU) that cannot be used as it is."""


class MissingExtra(UserError, ImportError):
    """An optional part is not installed; the message says which ``pip install`` brings it."""


class MissingTool(UserError, OSError):
    """A program or file the FMU build needs is missing (a C compiler, a C or FMI header, a source
    file of the package); the message names it and says how to get it."""


# The user's mistakes that fmu_src reports with its own classes (it cannot import this
# module: it ships flat inside the FMUs): a model parameter out of range (ParameterError), a
# road spec or road CSV that cannot be used (RoadError), a file the user named that is
# missing or not a readable regular file (UnreadableFile), an unknown ISO weighting
# (WeightingError), a controller law or parameter that is not allowed (ControlError).
_FMU_SRC = {"ParameterError": "fmu_src.truckcab_model", "RoadError": "fmu_src.road_profiles",
            "UnreadableFile": "fmu_src.road_profiles", "WeightingError": "fmu_src.iso_weighting",
            "ControlError": "fmu_src.cab_control"}


def __getattr__(name: str):
    """ParameterError, RoadError, UnreadableFile, WeightingError, ControlError (the fmu_src
    classes themselves, not copies), FMU_SRC_ERRORS (a tuple of them) and USER_ERRORS (what
    `truckcab` reports as the user's mistake: one line, exit EXIT_USER), imported on first use."""
    if name in _FMU_SRC:
        value = getattr(importlib.import_module(_FMU_SRC[name]), name)
    elif name == "FMU_SRC_ERRORS":
        value = tuple(__getattr__(n) for n in _FMU_SRC)
    elif name == "USER_ERRORS":
        value = (UserError,) + __getattr__("FMU_SRC_ERRORS")
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


_LAZY = (*_FMU_SRC, "FMU_SRC_ERRORS", "USER_ERRORS")       # by __getattr__
__all__ = ["UserError", "BadOption", "OutOfRange", "BadFile", "MissingExtra", "MissingTool", "EXIT_USER",
           "EXIT_INTERNAL", *_LAZY]
