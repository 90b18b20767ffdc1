"""The `pfs-drake` command line.

    pfs-drake profile SCENARIO --out DIR    off-line stage: v_skid, band, nominal plan
    pfs-drake simulate SCENARIO [--controller C] --out DIR
                       [--replay] [--meshcat] [--animate]
                                            the PFS diagram in Drake's Simulator
    pfs-drake replay RUN_DIR                replay.html (Meshcat recording) of a
                                            simulate output folder
    pfs-drake verify SCENARIO --out DIR     the paper's Lyapunov claims, checked
                                            numerically (exit 1 when one fails)
    pfs-drake campaign SPEC --out DIR [--workers N] [--dask ADDRESS | --dask-local N]
                       [--keep-runs] [--resume] [--in-process]
                                            scenario families x controllers with
                                            the optimal reference
    pfs-drake falsify SPEC --controller C --budget N --out DIR [--family F]
                                            search a family's envelope for the
                                            smallest STL robustness of
                                            "always d >= safety_distance"
    pfs-drake import SCENARIO.xml --out DIR [--planning-problem ID] [--vehicle 1|2|3]
                       [--smooth [SAMPLES]]
                                            a CommonRoad scene as scenario.yaml
                                            and trajectories/*.csv (extra
                                            .[commonroad])
    pfs-drake export RUN_DIR --format commonroad --out FILE.xml
                                            a run of an imported scene as a
                                            CommonRoad solution

Controllers C (--controller): {controllers}.

Exit codes: 0 success, 2 bad input (one line naming the field or option;
nothing is written to DIR), 1 other failure (one line; rerun with --debug
for the traceback).
"""

# This module's docstring is the `--help` description (`build_parser`), with
# the controllers of the registry filled in.

from __future__ import annotations

import argparse

from pfs_drake.app.cli.campaign import cmd_campaign
from pfs_drake.app.cli.common import CONTROLLER_NAMES
from pfs_drake.app.cli.export import cmd_export
from pfs_drake.app.cli.falsify import cmd_falsify
from pfs_drake.app.cli.import_scene import cmd_import
from pfs_drake.app.cli.profile import cmd_profile
from pfs_drake.app.cli.replay import cmd_replay
from pfs_drake.app.cli.simulate import cmd_simulate
from pfs_drake.app.cli.verify import cmd_verify


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line on stderr (exit 2),
    as every other error of the command: the usage is one `--help` away."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the `pfs-drake` command and its subcommands."""
    parser = OneLineParser(
        prog="pfs-drake",
        description=__doc__.format(controllers=", ".join(CONTROLLER_NAMES)),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--debug",
        action="store_true",
        help="print the Python traceback of an internal error (may also be "
        "given after the subcommand)",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser(
        "profile", help="off-line stage: skid bound, velocity band, nominal plan"
    )
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=cmd_profile)
    p = sub.add_parser(
        "simulate", help="simulate the PFS diagram (or the nominal baseline)"
    )
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument(
        "--controller",
        choices=CONTROLLER_NAMES,
        default=None,
        help="overrides the scenario's controller_name (default: that, else "
        "pfs; the folder's scenario.yaml records the one used); pfs: switch on "
        "the alarm; nominal: tracking law only (baseline); "
        "pfs_retime: pfs with resume: retime; stop_and_go: brake to rest on alarm; "
        "cbf_filter: tracking law through a control-barrier-function filter; "
        "st_planner: the predictive s-t speed planner (writes figures/st_planner)",
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--replay",
        action="store_true",
        help="also write replay.html: the run recorded with Meshcat, one "
        "self-contained file that plays offline in a browser",
    )
    p.add_argument(
        "--meshcat",
        action="store_true",
        help="serve the run live in Meshcat on a local port (URL printed); "
        "the diagram gets a Meshcat visualizer system",
    )
    p.add_argument(
        "--replay-rate",
        type=float,
        default=25.0,
        help="frames per second of replay.html and of the live view [Hz] "
        "(the live view publishes every whole number of control periods)",
    )
    p.add_argument(
        "--realtime-rate",
        type=float,
        default=1.0,
        help="with --meshcat: pace the simulation (1 = real time, 0 = flat out)",
    )
    p.add_argument(
        "--animate",
        action="store_true",
        help="also write figures/fig7.gif (Fig. 7 over time, with the "
        "distance and alarm traces)",
    )
    p.set_defaults(func=cmd_simulate)
    p = sub.add_parser(
        "replay",
        help="write RUN_DIR/replay.html from a simulate output folder "
        "(reads RUN_DIR/log.csv and RUN_DIR/scenario.yaml)",
    )
    p.add_argument("run_dir", help="output folder of pfs-drake simulate")
    p.add_argument("--rate", type=float, default=25.0, help="frames per second [Hz]")
    p.set_defaults(func=cmd_replay)
    p = sub.add_parser(
        "verify",
        help="check the paper's Lyapunov claims numerically "
        "(exit 0: all hold, 1: one fails, 2: bad input)",
    )
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--map-time",
        type=float,
        default=None,
        help="time of the frozen obstacle pose for the decrease maps [s] "
        "(default: the scenario's verify.map_time, else the alarming tick "
        "nearest the obstacle)",
    )
    p.add_argument(
        "--chatter-rate",
        type=float,
        default=None,
        help="more mode switches than this in any 1 s window is chattering [1/s] "
        "(default: the scenario's verify.chatter_rate, else 5)",
    )
    p.add_argument(
        "--stationary-duration",
        type=float,
        default=None,
        help="length of the stationary-obstacle runs [s] (default: the "
        "scenario's verify.stationary_duration, else 40)",
    )
    p.add_argument(
        "--strict",
        action="store_true",
        default=None,
        help="also fail when the derived decrease conditions do not cover "
        "every alarming state of the run (default: the scenario's "
        "verify.strict, else not)",
    )
    p.set_defaults(func=cmd_verify)
    p = sub.add_parser(
        "campaign",
        help="generated scenario families x controllers, with the optimal "
        "reference (results.csv, summary.json, summary.md, figures/)",
    )
    p.add_argument("spec", help="campaign spec YAML file")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local worker processes (default: the number of cores), each "
        "replaced by a fresh one every 15 scenarios (pydrake's memory leak)",
    )
    p.add_argument(
        "--in-process",
        action="store_true",
        help="run the scenarios one at a time in this process, not in a "
        "worker (to debug: tracebacks, pdb; its memory grows with the runs)",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--dask", metavar="ADDRESS", help="submit to this Dask scheduler"
    )
    where.add_argument(
        "--dask-local",
        type=int,
        metavar="N",
        help="start a Dask LocalCluster of N single-threaded workers",
    )
    p.add_argument(
        "--keep-runs",
        action="store_true",
        help="write each scenario file and its runs' log.csv/summary.json "
        "under DIR/runs/",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="keep the rows already in DIR/results.csv and run the rest",
    )
    p.set_defaults(func=cmd_campaign)
    p = sub.add_parser(
        "falsify",
        help="search a family's declared obstacle envelope for the smallest STL "
        "robustness of 'always d >= safety_distance' (differential evolution)",
    )
    p.add_argument("spec", help="campaign spec YAML file (families, base scenario)")
    p.add_argument("--controller", required=True, help="controller to falsify")
    p.add_argument(
        "--budget", type=int, required=True, help="at most this many simulations"
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--family", default=None, help="family to search (default: the first)"
    )
    p.add_argument(
        "--scenario",
        type=int,
        default=0,
        help="which generated scenario of the family gives the path and plan",
    )
    p.add_argument(
        "--seed", type=int, default=None, help="optimiser seed (default: spec seed)"
    )
    p.set_defaults(func=cmd_falsify)
    p = sub.add_parser(
        "import",
        help="a CommonRoad XML scene as a scenario folder: DIR/scenario.yaml and "
        "DIR/trajectories/*.csv (needs pip install -e '.[commonroad]')",
    )
    p.add_argument("scenario", help="CommonRoad scenario XML file")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--planning-problem",
        type=int,
        default=None,
        help="the planning problem's ID (required when the file has several)",
    )
    p.add_argument(
        "--vehicle",
        type=int,
        choices=(1, 2, 3),
        default=2,
        help="CommonRoad vehicle parameter set: 1 Ford Escort, 2 BMW 320i "
        "(default), 3 VW Vanagon",
    )
    p.add_argument(
        "--smooth",
        type=int,
        nargs="?",
        const=9,  # pfs_drake.scenes.smoothing.DEFAULT_WINDOW (a test checks)
        default=None,
        metavar="SAMPLES",
        help="smooth the recorded positions (a least-squares quadratic over an "
        "odd number of SAMPLES around each, 9 without a number) before the "
        "speed and acceleration checks; refused where it moves a position by "
        "more than 1 m; default: off, positions as recorded",
    )
    p.set_defaults(func=cmd_import)
    p = sub.add_parser(
        "export",
        help="a run of an imported scene (a simulate output folder) as a "
        "CommonRoad solution file (needs pip install -e '.[commonroad]')",
    )
    p.add_argument("run_dir", help="a `pfs-drake simulate` output folder")
    p.add_argument("--format", choices=("commonroad",), required=True)
    # dest out_file: `main` checks an `out` attribute as a folder.
    p.add_argument("--out", dest="out_file", required=True, help="the .xml file")
    p.set_defaults(func=cmd_export)
    return parser
