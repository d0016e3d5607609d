"""Geometry shared by the stages: in-plane poses of the scan plane (inplane.py) and triangle
meshes (mesh.py). Imports only errors and tolerance."""
