"""pfs-drake: the Kyriakopoulos & Saridis (1993) Potential Fields Strategy in pydrake.

Subpackages follow the paper's concepts, in layers that import only
downwards (tests/test_layers.py):

* configuration: `declarations` (`setting`: each field declared once with
  its envelope and doc), `config` (the scenario's sections), `envelope` (the
  checks), `scenario_yaml` (the safe reader), `faults_config`, `outputs`;

* `model`: `geometry` (convex polygons), `path` (r(s), terrain), `robot`,
  `obstacle` (true motion), `dynamics` (the path dynamics LeafSystem (21));
* `offline`: `skid` (the skid bound SOCP (16) and the Newton-Euler contact
  model), `band` (the feasible velocity band (34)-(38)), `planner` (the
  time-optimal nominal plan), `plan` (`plan_path`: the off-line stage);
* `prediction`: `distance` (d(s, t) and its derivatives), `alarm_function`
  (F_a by LPs and closed form), `classifier` (the alarm classifier LeafSystem);
* `estimation`: `estimator` (sensor chain and Kalman filter);
* `control`: `laws` and `controller` (the PFS laws), `saturation` (band
  limits (80)), `allocation` and `allocation_program` (wheel forces
  (81)-(82)), `wheels` (wheel spin and steering), the baselines and the s-t
  planner (`st_planner/`, `st_controller`);
* `scenario` (load and check a scenario file) and `build` (`build_scenario`,
  `plan_offline`: a checked scenario built once);
* `sim`: `diagram` (`MakePfsDiagram`), `simulate`, `plots`;
* `verification`: `lyapunov` (`pfs-drake verify`); `campaign`: campaigns,
  soak, falsification;
* `app`: `cli` (the `pfs-drake` command, one module per command),
  `reference_docs` (docs/scenario.md, docs/campaign_spec.md).
"""

__version__ = "0.1.0"
