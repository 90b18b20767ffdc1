"""The `pfs-drake` command line (usage: `pfs_drake.app.cli.parser`).

One module per command (`profile`, `simulate`, `replay`, `verify`,
`campaign`, `falsify`, `import`: each a `cmd_*(args) -> exit code`), `common` (the
controller names, `load_and_plan`), `parser` (`build_parser`) and `main`
(`main`, `console_main`, the console script's entry point). The output
helpers live below the app layer, in `pfs_drake.outputs`; they, and every
name this module had before it became a package, are re-exported here.
"""

from pfs_drake.app.cli.campaign import cmd_campaign
from pfs_drake.app.cli.common import CONTROLLER_NAMES, load_and_plan
from pfs_drake.app.cli.falsify import MAX_FALSIFY_BUDGET, cmd_falsify
from pfs_drake.app.cli.import_scene import cmd_import
from pfs_drake.app.cli.main import _one_line, console_main, main
from pfs_drake.app.cli.parser import OneLineParser, build_parser
from pfs_drake.app.cli.profile import cmd_profile, write_profile_outputs
from pfs_drake.app.cli.replay import cmd_replay
from pfs_drake.app.cli.simulate import (
    _number,
    cmd_simulate,
    write_diagram_graphviz,
    write_run_views,
)
from pfs_drake.app.cli.verify import cmd_verify
from pfs_drake.outputs import (
    PROFILE_COLUMNS,
    BadOutput,
    OutputDir,
    _existing_ancestor,
    check_output_dir,
    profile_rows,
    versions,
    write_csv,
    write_scenario,
)

__all__ = [
    "CONTROLLER_NAMES",
    "MAX_FALSIFY_BUDGET",
    "PROFILE_COLUMNS",
    "BadOutput",
    "OneLineParser",
    "OutputDir",
    "build_parser",
    "check_output_dir",
    "cmd_campaign",
    "cmd_falsify",
    "cmd_import",
    "cmd_profile",
    "cmd_replay",
    "cmd_simulate",
    "cmd_verify",
    "console_main",
    "load_and_plan",
    "main",
    "profile_rows",
    "versions",
    "write_csv",
    "write_diagram_graphviz",
    "write_profile_outputs",
    "write_run_views",
    "write_scenario",
    # Private, kept importable from here as before the split.
    "_existing_ancestor",
    "_number",
    "_one_line",
]
