"""Road spectra, profiles and axle inputs: see fmu_src/road_profiles.py.

The implementation lives beside the FMU sources because RoadProfile.fmu
ships it; this module is the harness's name for it.
"""
from fmu_src.road_profiles import *  # noqa: F401,F403
from fmu_src.road_profiles import (ISO8608_GD0, N0_ISO, N0_PAPER, ROAD_SPEC_HELP, S0_PAPER, Bump,  # noqa: F401
                                   ISO8608PSD, MeasuredRoad, RandomRoad, Road, SineSweep, Step, SumOfSines, band_for,
                                   iso8608_psd, paper_psd, road_from_spec, temporal_psd)

