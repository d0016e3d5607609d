"""Host-only code: needs a running Rhino 8 (RhinoCommon, rhinoscriptsyntax, Eto). Tests skip this folder
by path (tests/plugin/conftest.py HOST_ONLY) and only compile it."""
