import numpy as np
from scipy.spatial.transform import Rotation

from visynth.sim.frames import (
    cv_pose_to_tartanair,
    cv_to_gl_pose,
    gl_to_cv_pose,
    invert_pose,
    look_at,
    make_pose,
    quat_wxyz_to_xyzw,
    quat_xyzw_to_wxyz,
    tartanair_to_cv_pose,
)


def random_poses(n=20, seed=0):
    rng = np.random.default_rng(seed)
    return make_pose(Rotation.random(n, random_state=seed).as_matrix(), rng.normal(size=(n, 3)) * 5)


def tartanair_ned2cam(rows):
    """TartanAir's own ned2cam (tartanair_tools/evaluation/transformation.py), written from its description:
    T = [[0,1,0,0],[0,0,1,0],[1,0,0,0],[0,0,0,1]]; pose_cam = T @ pose_ned @ inv(T)."""
    T = np.array([[0, 1, 0, 0], [0, 0, 1, 0], [1, 0, 0, 0], [0, 0, 0, 1]], dtype=np.float64)
    out = []
    for r in rows:
        M = make_pose(Rotation.from_quat(r[3:]).as_matrix(), r[:3])
        out.append(T @ M @ np.linalg.inv(T))
    return np.array(out)


def test_tartanair_round_trip():
    T = random_poses()
    assert np.allclose(tartanair_to_cv_pose(cv_pose_to_tartanair(T)), T, atol=1e-12)


def test_tartanair_matches_ned2cam_relation():
    # TartanAir's ned2cam turns its NED poses into poses whose body axes are OpenCV's; the world axes differ
    # from ours by a fixed rotation W. So ned2cam(ours -> tartanair) = W @ ours for one constant W.
    T = random_poses()
    cam = tartanair_ned2cam(cv_pose_to_tartanair(T))
    W = cam[0] @ invert_pose(T[0])
    assert np.allclose(W[:3, 3], 0, atol=1e-12)
    for a, b in zip(cam, T):
        assert np.allclose(a, W @ b, atol=1e-12)


def test_tartanair_known_axes():
    # A camera at the origin looking along +x (world), image down = -z: in NED its body x (forward) is +x,
    # body y (right) is -y world = +y_ned, body z (down) is -z world = +z_ned: identity rotation.
    R = look_at(np.zeros(3), np.array([1.0, 0, 0]))
    row = cv_pose_to_tartanair(make_pose(R, np.array([1.0, 2.0, 3.0])))[0]
    assert np.allclose(row[:3], [1.0, -2.0, -3.0])
    assert np.allclose(Rotation.from_quat(row[3:]).as_matrix(), np.eye(3), atol=1e-12)


def test_gl_convention():
    T = random_poses(5)
    G = cv_to_gl_pose(T)
    assert np.allclose(gl_to_cv_pose(G), T)
    # the GL camera looks along its -z: the same world direction as the OpenCV camera's +z
    assert np.allclose(-G[:, :3, 2], T[:, :3, 2])
    assert np.allclose(G[:, :3, 3], T[:, :3, 3])


def test_invert_and_quaternions():
    T = random_poses(5)
    assert np.allclose(invert_pose(T) @ T, np.eye(4), atol=1e-12)
    q = Rotation.random(4, random_state=1).as_quat()
    assert np.allclose(quat_wxyz_to_xyzw(quat_xyzw_to_wxyz(q)), q)
    assert np.allclose(quat_xyzw_to_wxyz(q)[:, 0], q[:, 3])


def test_look_at():
    R = look_at(np.array([0.0, 0, 1]), np.array([0.0, 5, 1]))
    assert np.allclose(R[:, 2], [0, 1, 0])  # forward
    assert np.allclose(R[:, 1], [0, 0, -1])  # image down = world down
    assert np.allclose(np.linalg.det(R), 1.0)
