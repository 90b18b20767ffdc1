"""Figures for papers and reports: the CLI's name for `pfs_drake.sim.plots`.

The helpers moved to `pfs_drake.sim.plots` (issue 21: campaign and
verification draw with them, and may not import the app layer); this module
re-exports every name it had, so `from pfs_drake.app import plots` and
`plots.save(...)` work as before (a test's monkeypatch of `plots.save` or
`plots.fig9` here reaches the CLI's calls, which look the names up here).
"""

from pfs_drake.sim.plots import (  # noqa: F401
    ConvexPolygon,
    _finish,
    draw_obstacle_snapshots,
    draw_polygon,
    fig7,
    fig8,
    fig9,
    matplotlib,
    nominal_collision,
    np,
    os,
    path_figure,
    plt,
    save,
    st_planner_figure,
    traces,
    velocity_band_figure,
    wheels,
)
