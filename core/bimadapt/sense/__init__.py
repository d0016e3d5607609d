"""Workpiece sensing: profiler models, simulation, as-built generators, collection plans, scan files."""
