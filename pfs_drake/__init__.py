"""pfs-drake: the Kyriakopoulos & Saridis (1993) Potential Fields Strategy in pydrake.

Modules follow the paper's concepts:

* off-line: `path` (r(s)), `robot`, `dynamics` (path dynamics LeafSystem),
  `bounds` (skid bound SOCP and the shared Newton-Euler contact model), `band`
  (feasible velocity band), `planning` (time-optimal nominal plan), `offline`;
* prediction: `geometry` (convex polygons), `distance` (d(s, t) and its
  derivatives), `prediction` (the alarm function's LPs and closed form),
  `obstacle` (true motion), `estimator` (sensor chain and Kalman filter),
  `alarm` (the alarm classifier LeafSystem);
* control: `controller` (PFS laws), `saturation` (band limits (80)),
  `allocation` (wheel forces), `kinematics` (wheel spin and steering);
* the diagram and its use: `diagram` (`MakePfsDiagram`), `simulate`, `scenario`
  (typed YAML), `plots`, `cli` (the `pfs-drake` command).
"""

__version__ = "0.1.0"
