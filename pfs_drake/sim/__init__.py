"""The full Drake diagram (`MakePfsDiagram`), its simulation and logs."""
