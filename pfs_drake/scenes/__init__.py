"""Recorded scenes brought into the project's scenario format.

`commonroad_import` reads a CommonRoad XML file (the optional extra
`pip install -e '.[commonroad]'`, imported lazily: the package works
without it) and writes a scenario folder; `geometry` holds the plane
geometry of the mapping (route crop, waypoint fit, footprints), plain
numpy, and `vehicle` the CommonRoad vehicle parameter sets mapped onto the
robot section. This layer sits above the build stage (it checks the part
of the written scenario that the current loader reads with
`pfs_drake.scenario`) and below the simulation.
"""
