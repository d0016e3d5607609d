"""Execution and hand-back: robot programs (KRL) and results written back into new models (IFC, USD, .3dm)."""
