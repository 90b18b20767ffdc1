"""The paper's case-study obstacle (Section 4), as test fixtures.

The shipped scenario `diagrams/scenarios/kyriakopoulos1993.yaml` holds the same
numbers; these constants let unit tests use the obstacle without a scenario.
"""

from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.model.obstacle import ObstacleMotion

# Side of the paper's square obstacle footprint (spec section 4), m.
PAPER_OBSTACLE_SIDE = 0.28

# The paper's case-study obstacle (spec section 4). Yaw and yaw rate are not
# given; a translating square keeps its orientation, so both are zero [choice].
PAPER_OBSTACLE_MOTION = ObstacleMotion(
    position=(4.0, 7.0),
    velocity=(0.04, -0.075),
    acceleration=(0.094, -0.041),
)


def paper_obstacle_footprint() -> ConvexPolygon:
    """The paper's obstacle footprint: a 0.28 m square centred at the origin."""
    return ConvexPolygon.from_box(PAPER_OBSTACLE_SIDE, PAPER_OBSTACLE_SIDE, "obstacle")
