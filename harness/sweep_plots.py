"""Former path of ``harness.sweep.plots`` (harness/sweep/plots.py), kept for scripts written against it.

The same module object, not a copy: ``harness.sweep_plots.X is harness.sweep.plots.X``.
"""
import sys

from harness.sweep import plots as _moved

sys.modules[__name__] = _moved
