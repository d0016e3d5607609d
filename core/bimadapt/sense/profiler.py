"""The profiler models moved to bimadapt/hardware/profiler.py: a sensor spec describes hardware,
which the cell file (model/cell.py) and sense/ both read. The names stay importable from here."""

from ..hardware.profiler import (  # noqa: F401 (re-exported)
    GOCATOR_2350, HOKUYO_URG04LX, MAX_RANGE_MM, MIN_SPACING_MM, OPTIONAL_FIELDS, PRESETS, ProfilerSpec, generic, preset,
    read_sensor_spec, sensor_from, spec_from_dict, spec_problem,
)
