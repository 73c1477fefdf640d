"""Former path of ``harness.sweep.study`` (harness/sweep/study.py), kept for scripts written against it.

The same module object, not a copy: ``harness.study.X is harness.sweep.study.X``.
"""
import sys

from harness.sweep import study as _moved

sys.modules[__name__] = _moved
