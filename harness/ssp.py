"""Former path of ``harness.active.ssp`` (harness/active/ssp.py), kept for scripts written against it.

``python -m harness.ssp`` still writes dist/TruckCabActive.ssp; as an import it
is the same module object: ``harness.ssp.X is harness.active.ssp.X``.
"""
import sys

from harness.active import ssp as _moved

if __name__ == "__main__":
    sys.exit(_moved.main())
sys.modules[__name__] = _moved
