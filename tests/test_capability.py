"""The capability map: lookups, the approach-line rule, files, and the shipped map."""

from __future__ import annotations

import numpy as np
import pytest

from dual_retrieval_env import tgraph
from dual_retrieval_env.arm import capability
from dual_retrieval_env.arm.capability import CapabilityMap, MountKey, approach_from_pose
from dual_retrieval_env.calibration.layout import default_mount, floor_coverage
from dual_retrieval_env.world.scene import DEFAULT_ROBOTS

KEY = MountKey(-0.3, -0.4, 0.5, 0.85)
DX = np.round(np.arange(-0.2, 0.2001, 0.05), 3)
Y = np.round(np.arange(-0.075, 0.5001, 0.05), 3)
YAW = np.array([-20.0, -10.0, 0.0, 10.0, 20.0])


def synthetic(pose: np.ndarray) -> CapabilityMap:
    z = np.array([0.19])
    return CapabilityMap(KEY, DX, Y, z, YAW, pose, approach_from_pose(pose, DX, Y, YAW))


def test_approach_needs_every_point_of_the_line_back_to_the_opening():
    pose = np.ones((len(DX), len(Y), 1, len(YAW)), dtype=bool)
    hole_i, hole_j = 4, 5  # dx = 0, y = 0.175
    pose[hole_i, hole_j, 0, :] = False
    m = synthetic(pose)
    yaw0 = 2  # straight along +y
    # Deeper spots straight behind the hole cannot be approached at yaw 0 ...
    assert not m.approach[hole_i, hole_j + 2, 0, yaw0]
    assert not m.can_approach(0.0, 0.275, 0.19, 0.0)
    # ... but can still hold the pose, and a spot beside the line is unaffected.
    assert m.can_pose(0.0, 0.275, 0.19, 0.0)
    assert m.can_approach(0.1, 0.275, 0.19, 0.0)
    # Spots in front of the hole do not pass it.
    assert m.can_approach(0.0, 0.075, 0.19, 0.0)


def test_lookups_are_nearest_cell_and_nothing_outside_the_grid():
    pose = np.zeros((len(DX), len(Y), 1, len(YAW)), dtype=bool)
    pose[:, :, 0, 2] = True  # only yaw 0 works anywhere
    m = synthetic(pose)
    assert m.can_pose(0.01, 0.3, 0.19, 4.0)  # nearest yaw cell is 0
    assert not m.can_pose(0.01, 0.3, 0.19, 6.0)  # nearest is 10
    assert not m.can_pose(0.5, 0.3, 0.19, 0.0)  # beyond the grid in x
    assert not m.can_pose(0.0, 0.3, 0.19 + capability.Z_TOLERANCE + 0.005, 0.0)  # unmeasured height
    assert m.reachable(0.0, 0.3, 0.19) and not m.reachable(0.0, 0.3, 0.05)
    np.testing.assert_array_equal(m.reachable(np.array([0.0, 0.9]), 0.3, 0.19), [True, False])


def test_save_load_round_trip_and_register(tmp_path):
    pose = np.random.default_rng(0).random((len(DX), len(Y), 1, len(YAW))) < 0.7
    m = synthetic(pose)
    path = tmp_path / m.key.filename()
    m.save(path)
    back = CapabilityMap.load(path)
    assert back.key == m.key
    np.testing.assert_array_equal(back.pose, m.pose)
    np.testing.assert_array_equal(back.approach, m.approach)
    key = MountKey(-0.9, -0.4, 0.5, 0.85)  # a mount no file exists for
    capability.register(CapabilityMap(key, m.dx, m.y, m.z, m.yaw, m.pose, m.approach))
    assert capability.for_mount(key).pose is m.pose


def test_digest_names_the_mount():
    assert KEY.digest() == MountKey(-0.3, -0.4, 0.5, 0.85).digest()
    assert KEY.digest() != MountKey(-0.3, -0.5, 0.5, 0.85).digest()


def test_default_layout_map_ships_with_the_package():
    key = default_mount()
    assert (capability.DATA_DIR / key.filename()).exists(), (
        "run python -m dual_retrieval_env.calibration.capability_maps"
    )
    m = capability.for_mount(key)
    assert m.z.tolist() == list(capability.DEFAULT_Z)
    assert 0.2 < m.approach.mean() < m.pose.mean() <= 1.0


def test_default_layout_both_arms_pick_most_of_the_floor():
    # The layout's bar: at least 75 % of the floor pickable by both arms, every spot
    # but the back corners by the side walls pickable by some arm.
    cov = floor_coverage(DEFAULT_ROBOTS, step=0.05)
    assert cov.both >= 0.75
    assert cov.none <= 0.02
    # Spots no arm can pick hug a side wall.
    xs = np.arange(cov.grid.shape[0])
    assert set(np.argwhere(cov.grid == 0)[:, 0].tolist()) <= {int(xs[0]), int(xs[-1])}


def test_capability_limits_the_tgraph():
    # An object far to the right is out of robot 0's map but inside robot 1's.
    from dual_retrieval_env.world.scene import Scene, SceneObject, Shelf

    s = Scene(Shelf(), DEFAULT_ROBOTS, (SceneObject(0.50, 0.45, 0.03, 0.2), SceneObject(0.0, 0.3, 0.03, 0.2)), 1)
    reach0, reach1 = tgraph.in_reach(s, 0), tgraph.in_reach(s, 1)
    assert not reach0[0] and reach1[0]
    assert 0 not in tgraph.accessible(s, 0)


@pytest.mark.parametrize("z", [0.05, 0.40])
def test_grasp_heights_the_map_never_measured_are_not_reachable(z):
    m = capability.for_mount(default_mount())
    assert not m.reachable(0.0, 0.2, z).any()


def test_each_arm_has_the_map_of_its_own_side():
    # The slot pedestals stand on each arm's outer side, where the elbow swings when
    # the hand reaches across: robot 1 must not borrow robot 0's map (it did, and
    # the T-graph then blocked picks on robot 1's inner side that the arm makes).
    from dual_retrieval_env.world.scene import Scene, SceneObject, Shelf

    s = Scene(Shelf(), DEFAULT_ROBOTS, (SceneObject(0.0, 0.3, 0.03, 0.2),), 0)
    k0, k1 = capability.mount(s, 0), capability.mount(s, 1)
    assert (k0.side, k1.side) == (-1.0, 1.0)
    assert k0.filename() != k1.filename()
    for k in (k0, k1):
        assert (capability.DATA_DIR / k.filename()).exists(), (
            "run python -m dual_retrieval_env.calibration.capability_maps"
        )
    m0, m1 = capability.for_mount(k0), capability.for_mount(k1)
    # Nearly mirror images (the Panda's links are nearly symmetric), but not the same.
    mirrored = m0.mirrored()
    agree = float((mirrored.pose == m1.pose).mean())
    assert 0.85 < agree < 0.99
    assert not np.array_equal(m0.pose, m1.pose)


def test_mirrored_map_and_the_side_check():
    m = capability.for_mount(default_mount())
    back = m.mirrored().mirrored()
    assert back.key == m.key and back.q is None
    np.testing.assert_array_equal(back.pose, m.pose)
    assert m.mirrored().key.side == -m.key.side
    with pytest.raises(ValueError, match="side"):
        MountKey(-0.3, -0.4, 0.5, 0.85, 0.0)
    # A mount with only the other side registered gets it mirrored.
    key = MountKey(-0.7, -0.4, 0.5, 0.85, -1.0)
    capability.register(CapabilityMap(key, m.dx, m.y, m.z, m.yaw, m.pose, m.approach))
    other = capability.for_mount(MountKey(-0.7, -0.4, 0.5, 0.85, 1.0))
    np.testing.assert_array_equal(other.pose, m.pose[::-1, :, :, ::-1])
