"""Pose helpers shared by the stages."""

import numpy as np

from dlo.geometry import backed_off, rot_z, transform


def test_a_pose_backs_off_along_its_own_approach_and_the_original_stays():
    down = np.diag([1.0, -1.0, -1.0])  # a TCP looking straight down: its z (the approach) is -z
    T = transform(rot_z(0.3) @ down, [0.4, -0.2, 0.1])
    pre = backed_off(T, 0.05)
    np.testing.assert_allclose(pre[:3, 3], [0.4, -0.2, 0.15])  # up, out of the approach
    np.testing.assert_array_equal(pre[:3, :3], T[:3, :3])
    np.testing.assert_allclose(T[:3, 3], [0.4, -0.2, 0.1])
    np.testing.assert_allclose(backed_off(T, 0.05), T @ transform(None, [0.0, 0.0, -0.05]), atol=1e-15)
