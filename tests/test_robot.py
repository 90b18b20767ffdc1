import numpy as np
import pytest
from conftest import BOX, make_robot

from pfs_drake.model.robot import Wheel


def test_derived_bounds_and_inertia():
    dut = make_robot()
    assert dut.U1 == pytest.approx(4 * 35.0)  # (25) with c1 = 1, 4 driven wheels
    assert dut.U2 == pytest.approx(4 * 15.0)  # (26)
    assert dut.I_zz == 32.0 and dut.I_c == 32.0
    assert dut.footprint_polygon.area == pytest.approx(0.52 * 0.30)
    given = make_robot(U1=140.0, U2=60.0, c1=0.5)
    assert (given.U1, given.U2) == (140.0, 60.0)
    assert make_robot(c1=0.5).U1 == pytest.approx(70.0)


@pytest.mark.parametrize(
    "overrides, message",
    [
        (dict(mass=-1.0), "robot.mass"),
        (dict(mass=0.0), "robot.mass"),
        (dict(friction=0.0), "robot.friction"),
        (dict(top_speed=np.inf), "robot.top_speed"),
        (dict(cog_height=-0.1), "robot.cog_height"),
        (dict(footprint=BOX[::-1]), "counter-clockwise"),
        (dict(footprint=[[0, 0], [2, 0], [1, 0.2], [2, 2], [0, 2]]), "convex"),
        (dict(inertia=[[1, 2, 0], [0, 1, 0], [0, 0, 1]]), "symmetric"),
        (dict(inertia=-3.0), "positive definite"),
        (dict(wheels=[]), "robot.wheels"),
        (dict(wheels=[Wheel((0, 0), driven=False)]), "driven"),
        (dict(wheels=[Wheel((0, 0), radius=0.0)]), r"wheels\[0\].radius"),
        (dict(U1=-5.0), "robot.U1"),
    ],
)
def test_bad_robot(overrides, message):
    with pytest.raises(ValueError, match=message):
        make_robot(**overrides)
