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


# Raised by the model itself (fmu_src cannot import this module): a parameter out of range.
USER_ERRORS = (UserError, ParameterError)

__all__ = ["UserError", "BadOption", "OutOfRange", "BadFile", "MissingExtra", "ParameterError",
           "USER_ERRORS", "EXIT_USER", "EXIT_INTERNAL"]
