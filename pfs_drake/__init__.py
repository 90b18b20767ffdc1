"""pfs-drake: the Kyriakopoulos & Saridis (1993) Potential Fields Strategy in pydrake.

Subpackages follow the paper's concepts:

* `model`: `geometry` (convex polygons), `path` (r(s), terrain), `robot`,
  `obstacle` (true motion), `dynamics` (the path dynamics LeafSystem (21));
* `offline`: `skid` (the skid bound SOCP (16) and the Newton-Euler contact
  model), `band` (the feasible velocity band (34)-(38)), `planner` (the
  time-optimal nominal plan), `plan` (`plan_offline`);
* `prediction`: `distance` (d(s, t) and its derivatives), `alarm_function`
  (F_a by LPs and closed form), `classifier` (the alarm classifier LeafSystem);
* `estimation`: `estimator` (sensor chain and Kalman filter);
* `control`: `controller` (the PFS laws), `saturation` (band limits (80)),
  `allocation` (wheel forces (81)-(82)), `wheels` (wheel spin and steering);
* `sim`: `diagram` (`MakePfsDiagram`), `simulate`;
* `verification`: `lyapunov` (`pfs-drake verify`);
* `app`: `cli` (the `pfs-drake` command), `plots`;
* `scenario`: typed YAML scenarios.
"""

__version__ = "0.1.0"
