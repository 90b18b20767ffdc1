"""Scoring that fits recorded traffic: contacts by who drove into whom, and
the progress along the path.

Recorded obstacles do not react: a follower drives into an ego that brakes
harder than the recorded car did, and that contact is not the ego's doing.
The contacts of one run are counted per *contact episode*: for obstacle j,
a maximal run of consecutive logged rows with a signed distance
`obs{j}_d` < 0 (rows where it is absent have no distance and end an
episode). The episode's *first contact* is its first row. At that row the
episode is

* `at_fault` when the obstacle's footprint centroid is ahead of the ego's
  along the ego's heading, (c_obs - c_ego) . (cos theta, sin theta) > 0:
  the ego drove into it;
* `rear` otherwise (a follower, or a car beside and behind the ego's
  centre, drove into it).

The rule is geometric, as the definition asks: an oncoming car that hits an
ego standing still counts as at fault too (recorded lanes have none), and a
side contact is split at the ego's centre. Episodes whose first row is the
first logged row (t = 0: the obstacle overlaps the ego's start) are also
counted as `contacts_at_start` (they are not a controller's doing either).

`progress`: the arc length s [m] of the last logged row (the end of the
recording, or the arrival).
"""

from __future__ import annotations

import numpy as np

# The summary fields that are also campaign results columns.
SCORE_COLUMNS = ("at_fault", "rear", "contacts_at_start", "progress")


def contact_episodes(d: np.ndarray) -> list[tuple[int, int]]:
    """(first, last + 1) row indices of the maximal runs of d < 0 (NaN, an
    absent obstacle, is not a contact)."""
    inside = np.nan_to_num(np.asarray(d, float), nan=np.inf) < 0.0
    edges = np.diff(np.concatenate([[0], inside.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def contact_summary(col: dict, names) -> dict:
    """The `summary.json` fields of the module docstring, from a run's log
    columns `col` (name -> array: `x`, `y` and `obs{j}_x`, `obs{j}_y` are the
    footprints' centroids) and the obstacles' names: `at_fault`, `rear`,
    `contacts_at_start` (counts), `contacts` (one entry per episode:
    obstacle, kind, t_first [s], t_last [s], min_distance [m], ahead [m], the
    centroid offset along the ego's heading at first contact, at_start) and
    `progress` [m]."""
    episodes = []
    for j, name in enumerate(names):
        d = col[f"obs{j}_d"]
        for first, end in contact_episodes(d):
            ego = np.array([col["x"][first], col["y"][first]])
            obs = np.array([col[f"obs{j}_x"][first], col[f"obs{j}_y"][first]])
            heading = col["heading"][first]
            ahead = float(np.dot(obs - ego, [np.cos(heading), np.sin(heading)]))
            episodes.append(
                {
                    "obstacle": name,
                    "kind": "at_fault" if ahead > 0.0 else "rear",
                    "t_first": float(col["t"][first]),
                    "t_last": float(col["t"][end - 1]),
                    "min_distance": float(np.min(d[first:end])),
                    "ahead": ahead,
                    "at_start": bool(first == 0),
                }
            )
    episodes.sort(key=lambda e: (e["t_first"], e["obstacle"]))
    s = col["s"]
    return {
        "at_fault": sum(e["kind"] == "at_fault" for e in episodes),
        "rear": sum(e["kind"] == "rear" for e in episodes),
        "contacts_at_start": sum(e["at_start"] for e in episodes),
        "contacts": episodes,
        "progress": float(s[-1]) if len(s) else 0.0,
    }
