"""Guards of vision.camera: projection geometry, OpenCV equivalence, inversion, mounting."""

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vision.camera import BODY_FROM_CV, Camera, mount_rotation

# OpenCV's reprojection is double precision; ours evaluates the same polynomial in a
# different order: agreement to 1e-9 px is float rounding, not a tolerance of the model.
PIXEL_ATOL = 1e-9


def _quat(yaw_deg=0.0, pitch_deg=0.0, roll_deg=0.0):
    return Rotation.from_euler("ZYX", [yaw_deg, pitch_deg, roll_deg], degrees=True).as_quat(scalar_first=True)


def _cv2_pose(cam, position, quat):
    """rvec, tvec of OpenCV's world(NED) -> camera transform for an aircraft pose."""
    r_cn = cam.rotation_camera_to_ned(quat)
    r_wc = r_cn.T  # NED -> camera
    rvec, _ = cv2.Rodrigues(r_wc)
    tvec = -r_wc @ cam.centre_ned(position, quat)
    return rvec, tvec


def _points_in_view(cam, position, quat, rng, n=400, max_angle_deg=50.0):
    """NED points at 5-2000 m inside a cone about the optical axis."""
    ang = np.radians(rng.uniform(0, max_angle_deg, n))
    az = rng.uniform(0, 2 * np.pi, n)
    ray = np.stack([np.sin(ang) * np.cos(az), np.sin(ang) * np.sin(az), np.cos(ang)], axis=-1)
    rng_m = rng.uniform(5, 2000, n)
    return cam.centre_ned(position, quat) + (ray * rng_m[:, None]) @ cam.rotation_camera_to_ned(quat).T


def test_ned_point_projects_to_analytic_pixel_with_heading_and_lever_arm():
    f, cx, cy = 500.0, 319.5, 179.5
    K = np.array([[f, 0, cx], [0, f, cy], [0, 0, 1]])
    cam = Camera(640, 360, K, np.zeros(5), "pinhole", BODY_FROM_CV, lever_arm=(1.0, 0.0, 0.0))
    position = np.array([10.0, 20.0, -30.0])
    quat = _quat(yaw_deg=90.0)  # heading east: body x = east, body y (right) = south
    centre = position + [0.0, 1.0, 0.0]  # lever arm 1 m forward = 1 m east
    point = centre + [-20.0, 100.0, -5.0]  # 100 m ahead, 20 m right (south), 5 m up
    pix, ok = cam.project(point[None], position, quat)
    assert ok[0]
    np.testing.assert_allclose(pix[0], [cx + f * 20 / 100, cy - f * 5 / 100], atol=1e-9)


def test_point_behind_camera_is_flagged_not_projected():
    cam = Camera.from_fov((640, 360), 90.0)
    _, ok = cam.project(np.array([[-50.0, 0.0, 0.0], [50.0, 0.0, 0.0]]), np.zeros(3), _quat())
    assert ok.tolist() == [False, True]


@pytest.mark.parametrize(
    "dist",
    [
        [-0.28, 0.09, 0.0012, -0.0007, -0.012],  # wide action-camera lens, 5 coefficients
        [-0.1, 0.02, 0.0005, 0.0003, 0.001, 0.02, -0.01, 0.003],  # rational model, 8 coefficients
    ],
)
def test_projection_matches_cv2_projectpoints_standard_model(dist):
    rng = np.random.default_rng(3)
    mount = mount_rotation(pitch_deg=-5)
    cam = Camera.from_fov((1280, 720), 100.0, dist=dist, rotation=mount, lever_arm=(-0.4, 0, -0.5))
    position, quat = np.array([300.0, -40.0, -20.0]), _quat(37.0, 8.0, -65.0)
    pts = _points_in_view(cam, position, quat, rng, max_angle_deg=45.0)
    pix, ok = cam.project(pts, position, quat)
    rvec, tvec = _cv2_pose(cam, position, quat)
    ref, _ = cv2.projectPoints(pts, rvec, tvec, cam.K, cam.dist)
    assert ok.all()
    np.testing.assert_allclose(pix, ref[:, 0], atol=PIXEL_ATOL)


def test_projection_matches_cv2_fisheye_projectpoints():
    rng = np.random.default_rng(4)
    cam = Camera.default((1280, 720))
    assert cam.model == "fisheye"
    position, quat = np.array([-120.0, 55.0, -35.0]), _quat(-140.0, -20.0, 110.0)
    pts = _points_in_view(cam, position, quat, rng, max_angle_deg=80.0)
    pix, ok = cam.project(pts, position, quat)
    rvec, tvec = _cv2_pose(cam, position, quat)
    ref, _ = cv2.fisheye.projectPoints(pts[:, None, :], rvec, tvec, cam.K, cam.dist)
    assert ok.all()
    np.testing.assert_allclose(pix, ref[:, 0], atol=PIXEL_ATOL)


@pytest.mark.parametrize("model", ["pinhole", "fisheye"])
def test_backprojection_inverts_projection_over_the_whole_image(model):
    if model == "fisheye":
        cam = Camera.default((640, 360))
    else:
        cam = Camera.from_fov((640, 360), 100.0, dist=[-0.28, 0.09, 0.0012, -0.0007, -0.012])
    position, quat = np.array([1.0, 2.0, -25.0]), _quat(12.0, 3.0, 40.0)
    pixels = cam.pixel_grid(step=7).reshape(-1, 2)
    bearings, ok = cam.backproject(pixels, quat)
    assert ok.all()
    np.testing.assert_allclose(np.linalg.norm(bearings, axis=-1), 1.0, atol=1e-12)
    ranges = np.linspace(3.0, 3000.0, len(pixels))
    points = cam.centre_ned(position, quat) + bearings * ranges[:, None]
    pix, in_front = cam.project(points, position, quat)
    assert in_front.all()
    np.testing.assert_allclose(pix, pixels, atol=1e-7)


def test_projection_over_many_poses_equals_pose_by_pose():
    rng = np.random.default_rng(5)
    cam = Camera.default((640, 360))
    positions = rng.normal(0, 50, (6, 3))
    quats = Rotation.random(6, random_state=rng).as_quat(scalar_first=True)
    pts = rng.normal(0, 200, (50, 3))
    pix, ok = cam.project(pts, positions, quats)
    assert pix.shape == (6, 50, 2) and ok.shape == (6, 50)
    for f in range(6):
        p1, o1 = cam.project(pts, positions[f], quats[f])
        np.testing.assert_array_equal(o1, ok[f])
        np.testing.assert_allclose(p1[o1], pix[f][o1], atol=1e-9)
    b, _ = cam.backproject(pix[0][ok[0]], quats)
    assert b.shape == (6, int(ok[0].sum()), 3)


def test_points_beyond_the_lens_fold_over_are_flagged_invalid():
    # A strong barrel k1 makes r(1 + k1 r^2) fold back beyond r = 1/sqrt(3|k1|): without the
    # valid-field check a point at 75 deg would land back inside the image.
    cam = Camera.from_fov((640, 360), 90.0, dist=[-0.3, 0.0, 0.0, 0.0, 0.0])
    fold = np.degrees(np.arctan(1.0 / np.sqrt(3 * 0.3)))
    assert abs(np.degrees(cam.max_field_angle) - fold) < 0.05
    ang = np.radians([10.0, 75.0])
    pts = np.stack([np.sin(ang), np.zeros(2), np.cos(ang)], axis=-1)
    _, ok = cam.project_camera(pts)
    assert ok.tolist() == [True, False]


def test_default_camera_field_of_view_and_mounting_are_as_documented():
    cam = Camera.default((1280, 720))
    hfov, vfov = cam.field_of_view()
    assert abs(hfov - 110.0) < 1e-6 and 55.0 < vfov < 70.0
    # the optical axis points 5 deg below the body x axis, the image x axis to the body's right
    axis_body = cam.rotation @ [0, 0, 1]
    assert np.isclose(np.degrees(np.arcsin(axis_body[2])), 5.0)
    np.testing.assert_allclose(cam.rotation @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(cam.lever_arm, [-0.4, 0.0, -0.5])
    small = cam.resized((640, 360))
    assert abs(small.field_of_view()[0] - hfov) < 1e-6


def test_calibration_round_trips_through_dict_and_rejects_bad_keys():
    cam = Camera.default((640, 360))
    back = Camera.from_dict(cam.to_dict())
    for name in ("K", "dist", "rotation", "lever_arm"):
        np.testing.assert_array_equal(getattr(back, name), getattr(cam, name))
    assert back.model == cam.model and back.size == cam.size
    bad = cam.to_dict() | {"focal": 3}
    with pytest.raises(ValueError, match="unknown key 'focal'"):
        Camera.from_dict(bad)
    with pytest.raises(ValueError, match="fisheye.*4"):
        Camera.from_dict(cam.to_dict() | {"dist": [0.1, 0.2]})
    tilted = Camera.from_dict(cam.to_dict() | {"mount": {"pitch": -5.0, "lever_arm": [-0.4, 0, -0.5]}})
    np.testing.assert_allclose(tilted.rotation, cam.rotation, atol=1e-12)
