"""pfs-drake: the Kyriakopoulos & Saridis (1993) Potential Fields Strategy in pydrake.

Modules follow the paper's concepts: `path`, `robot`, `dynamics`, `bounds` (skid
bound), `band` (feasible velocity band), `planning` (nominal plan), `geometry`,
`alarm`, `estimator`, `scenario`, `cli`.
"""

__version__ = "0.1.0"
