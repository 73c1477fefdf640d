"""The project's exceptions: what is the user's mistake and what is a bug.

A user's mistake (a bad option, a file that cannot be used, a value out of range, an
optional part not installed) is one of the classes below; ``truckcab`` prints it as one
line naming the option, file or parameter and exits 2.  Every other exception reaching the
command line is a bug in TruckCab: one line saying so, the traceback, exit
``EXIT_INTERNAL``.

Each class also derives from the built-in exception a caller would catch without knowing
TruckCab (``ValueError``, ``OSError``, ``ImportError``), so ``except ValueError`` keeps
working for scripts written before these classes existed.
"""

from __future__ import annotations

from fmu_src.cab_control import ControlError
from fmu_src.iso_weighting import WeightingError
from fmu_src.road_profiles import RoadError, UnreadableFile
from fmu_src.truckcab_model import ParameterError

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


# The user's mistakes that fmu_src reports with its own classes (it cannot import this
# module: it ships flat inside the FMUs): a model parameter out of range (ParameterError), a
# road spec or road CSV that cannot be used (RoadError), a file the user named that is
# missing or not a readable regular file (UnreadableFile), an unknown ISO weighting
# (WeightingError), a controller law or parameter that is not allowed (ControlError).
FMU_SRC_ERRORS = (ParameterError, RoadError, UnreadableFile, WeightingError, ControlError)

# What `truckcab` reports as the user's mistake: one line, exit EXIT_USER.
USER_ERRORS = (UserError,) + FMU_SRC_ERRORS

__all__ = ["UserError", "BadOption", "OutOfRange", "BadFile", "MissingExtra", "ParameterError", "RoadError",
           "UnreadableFile", "WeightingError", "ControlError", "FMU_SRC_ERRORS", "USER_ERRORS", "EXIT_USER",
           "EXIT_INTERNAL"]
