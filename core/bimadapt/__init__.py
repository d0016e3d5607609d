"""bimadapt: BIM-driven adaptive joint work for construction robots.

The public API; the CLI and the CAD plugins call only what is named here.
"""

__version__ = "0.1.0"
