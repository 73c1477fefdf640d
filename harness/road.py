"""Road spectra, profiles and axle inputs (the paper's PSD, ISO 8608, events, CSV).

One home: fmu_src/road_profiles.py, beside the FMU sources, because
RoadProfile.fmu ships it.  ``harness.road`` is not a copy or a re-export list
but the same module object, so ``harness.road.X is fmu_src.road_profiles.X``
for every name, and user scripts keep the path the README shows.
"""
import sys

from fmu_src import road_profiles

sys.modules[__name__] = road_profiles
