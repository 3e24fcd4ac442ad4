"""Guards of the renderer: geometry of what is drawn, its truth, blur, poses, video time stamps."""

import av
import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipeline.sim.cockpit.pose import interpolate_poses
from pipeline.sim.cockpit.renderer import Renderer
from pipeline.sim.cockpit.scene import Environment, Pylons
from pipeline.sim.cockpit.video import H264Writer, frame_times
from vision.camera import BODY_FROM_CV, Camera

# A plain scene: coarse ground texture (fast), no haze, noise, canopy, glare or vignetting,
# so that measurements see the geometry only.
PLAIN = Environment(
    texture_resolution_m=8.0, boats=4, noise_dn=0.0, canopy=False, glare=False, vignetting=0.0, visibility_m=1e9
)


def _quat(yaw=0.0, pitch=0.0, roll=0.0):
    return Rotation.from_euler("ZYX", [yaw, pitch, roll], degrees=True).as_quat(scalar_first=True)


def _pylons(*specs):
    """Pylons from (north, east, colour) tuples."""
    base = np.array([[n, e, 0.0] for n, e, _ in specs]).reshape(-1, 3)
    return Pylons(base, 25.0, tuple(c for *_, c in specs), tuple(f"P{i}" for i in range(len(specs))), 0)


def _pinhole(size=(320, 180), hfov=90.0):
    return Camera.from_fov(size, hfov, rotation=BODY_FROM_CV)


def _horizon_angle(image):
    """Angle [deg] of the sky/water boundary: per column the sub-pixel row where the brightness
    crosses halfway between sky and water, then a least-squares line through the columns."""
    grey = image.astype(float).mean(axis=2)
    sky, water = np.percentile(grey, 95), np.percentile(grey, 5)
    mid = (sky + water) / 2
    cols, rows = [], []
    for c in range(grey.shape[1]):
        below = np.nonzero(grey[:, c] < mid)[0]
        if below.size == 0 or below[0] == 0:
            continue
        r = below[0]
        a, b = grey[r - 1, c], grey[r, c]
        rows.append(r - 1 + (a - mid) / (a - b))
        cols.append(c)
    slope = np.polyfit(cols, rows, 1)[0]
    return np.degrees(np.arctan(slope))


@pytest.mark.parametrize("roll", [-30.0, -10.0, 0.0, 15.0, 30.0])
def test_horizon_in_rendered_frame_rolls_with_the_aircraft_roll(roll):
    # level flight, pinhole lens along the body x axis: the horizon is a straight line through
    # the image centre, rotated by -roll (rolling right lifts the horizon's right end, y down).
    # The sky/ground background is rendered at half resolution: the edge is located to ~1 px,
    # so over 320 columns the fitted angle is good to atan(2/320) = 0.36 deg.
    renderer = Renderer(_pinhole(), Pylons.none(), PLAIN)
    frame = renderer.render(np.array([0.0, 0.0, -100.0]), _quat(roll=roll))
    assert abs(_horizon_angle(frame.image) - (-roll)) < 0.5


def test_pylon_truth_box_bounds_the_pixels_of_its_colour():
    cam = Camera.default((320, 180))
    renderer = Renderer(cam, _pylons((150.0, 12.0, "red")), PLAIN)
    position, quat = np.array([0.0, 0.0, -20.0]), _quat()
    frame = renderer.render(position, quat)
    assert len(frame.truth) == 1
    k, gate, index, x0, y0, x1, y1, visible, distance = frame.truth[0]
    b, g, r = (frame.image[..., i].astype(int) for i in range(3))
    red = (r > 120) & (r > 2 * g) & (r > 2 * b)
    ys, xs = np.nonzero(red)
    # pixel-edge convention: a box around pixel columns c0..c1 spans c0 - 0.5 .. c1 + 0.5; the
    # threshold may drop the half-covered edge pixels (white bands, anti-aliasing): 1 px slack
    assert x0 - 1 <= xs.min() - 0.5 and xs.max() + 0.5 <= x1 + 1
    assert y0 - 1 <= ys.min() - 0.5 and ys.max() + 0.5 <= y1 + 1
    # ... and the box is no larger: 1 px of anti-aliasing per side across, and along the height
    # the white tip (top 8 %) and dark skirt (bottom 6 %) that are not red
    assert (x1 - x0) - (xs.max() - xs.min() + 1) <= 2
    assert (y1 - y0) - (ys.max() - ys.min() + 1) <= 0.14 * (y1 - y0) + 2
    # the projected axis (base and top) lies inside the box
    axis = np.array([[150.0, 12.0, 0.0], [150.0, 12.0, -25.0]])
    pix, ok = cam.project(axis, position, quat)
    assert ok.all() and np.all((pix[:, 0] > x0) & (pix[:, 0] < x1) & (pix[:, 1] > y0 - 1) & (pix[:, 1] < y1 + 1))
    assert visible > 0.95 and abs(distance - np.hypot(150.4, 12.0)) < 1.0


def test_nearer_pylon_hides_the_farther_one_drawn_far_to_near():
    cam = _pinhole()
    position, quat = np.array([0.0, 0.0, -12.5]), _quat()
    alone = Renderer(cam, _pylons((200.0, 0.0, "red")), PLAIN).render(position, quat)
    both = Renderer(cam, _pylons((200.0, 0.0, "red"), (60.0, 0.0, "blue")), PLAIN).render(position, quat)
    assert alone.truth[0][7] > 0.95
    by_pylon = {row[0]: row for row in both.truth}
    assert by_pylon[1][7] > 0.95  # the near blue one is whole
    assert 0 not in by_pylon or by_pylon[0][7] < 0.2  # the far red one is behind it
    centre = both.image[90, 160].astype(int)  # the image centre sees both axes
    assert centre[0] > centre[2] + 60  # blue (BGR), not red


def test_pylon_half_out_of_the_image_has_about_half_visible():
    cam = _pinhole()
    position, quat = np.array([0.0, 0.0, -12.5]), _quat()
    # pylon axis on the left image edge: 45 deg to the left at 80 m
    frame = Renderer(cam, _pylons((80.0, -80.0, "blue")), PLAIN).render(position, quat)
    (_, _, _, x0, _, x1, _, visible, _) = frame.truth[0]
    assert x0 == -0.5 and 0.35 < visible < 0.65  # 7 samples across the face: 3 or 4 of them inside


def test_motion_blur_streak_length_is_rate_times_exposure_times_focal_length():
    env = Environment(**{**PLAIN.__dict__, "exposure_s": 0.01})
    cam = _pinhole()
    f = cam.K[0, 0]
    renderer = Renderer(cam, _pylons((40.0, 0.0, "blue")), env)
    empty = Renderer(cam, Pylons.none(), env)
    position, quat = np.array([0.0, 0.0, -12.5]), _quat()
    streak = 8.0  # px at the image centre
    yaw_rate = streak / (f * env.exposure_s)

    def edge_width(rates):
        # blur is linear: the pylon's own image is the difference with the empty scene
        diff = renderer.render(position, quat, rates).image.astype(float) - empty.render(position, quat, rates).image
        row = np.abs(diff[90, : 160 + 1]).sum(axis=-1)  # across the pylon's left edge at mid-height
        hi = row.max()
        ten = np.nonzero(row > 0.1 * hi)[0][0]
        ninety = np.nonzero(row > 0.9 * hi)[0][0]
        return ninety - ten

    sharp = edge_width((0.0, 0.0, 0.0))
    blurred = edge_width((0.0, 0.0, yaw_rate))
    assert sharp <= 2
    # a box blur of length L rises from 10 % to 90 % over 0.8 L; sampling and pixel edges: +-2 px
    assert abs(blurred - 0.8 * streak) <= 2.0


def test_pose_interpolation_slerps_attitude_and_recovers_body_rates():
    t = np.arange(0.0, 2.0, 0.01)
    roll_rate = 2.0  # rad/s about body x, constant
    quats = Rotation.from_euler("ZYX", np.stack([np.full_like(t, 0.3), np.zeros_like(t), roll_rate * t], -1))
    pos = np.stack([80.0 * t, np.zeros_like(t), np.full_like(t, -20.0)], -1)
    tf = np.array([-0.2, 0.005, 0.5, 1.2345])
    p, q, w = interpolate_poses(t, pos, quats.as_quat(scalar_first=True), tf)
    np.testing.assert_allclose(p[:, 0], 80.0 * tf, atol=1e-9)  # straight on before the first sample
    expected = Rotation.from_euler("ZYX", np.stack([np.full(3, 0.3), np.zeros(3), roll_rate * tf[1:]], -1))
    angle = (Rotation.from_quat(q[1:], scalar_first=True) * expected.inv()).magnitude()
    assert np.all(angle < 1e-9)
    np.testing.assert_allclose(w[1:], [[roll_rate, 0.0, 0.0]] * 3, atol=1e-6)
    np.testing.assert_allclose(w[0], 0.0)
    with pytest.raises(ValueError, match="outside the truth"):
        interpolate_poses(t, pos, quats.as_quat(scalar_first=True), [5.0])


def test_h264_writer_stamps_frame_k_at_k_over_fps_without_b_frames(tmp_path):
    path = tmp_path / "v.mp4"
    fps, n = 25, 12
    rng = np.random.default_rng(0)
    with H264Writer(path, fps, (64, 48)) as w:
        for _ in range(n):
            w.write(rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
    np.testing.assert_allclose(frame_times(path), np.arange(n) / fps, atol=1e-9)
    with av.open(str(path)) as c:
        stream = c.streams.video[0]
        assert stream.codec_context.name == "h264" and stream.codec_context.pix_fmt == "yuv420p"
        kinds = {int(f.pict_type) for f in c.decode(stream)}
    assert kinds <= {1, 2}  # AVPictureType I = 1, P = 2 (B = 3)
    cap = cv2.VideoCapture(str(path))
    stamps = []
    while cap.read()[0]:
        stamps.append(cap.get(cv2.CAP_PROP_POS_MSEC))
    assert len(stamps) == n
    np.testing.assert_allclose(stamps, np.arange(n) * 1000 / fps, atol=0.5)


def test_window_of_a_near_pylon_holds_every_pixel_it_covers():
    # near pylons are large and curved by the fisheye, and those passing beside the camera
    # straddle the lens' field boundary, where their outline samples do not bound their image
    import itertools

    from pipeline.sim.cockpit import pylons as pyl
    from pipeline.sim.cockpit.optics import pixel_rays

    cam = Camera.default((320, 180))
    rays_cam, _, ppr = pixel_rays(cam)
    straddling = 0
    for ahead, side, alt, roll in itertools.product(
        (-1.0, 1.0, 3.0, 8.0, 30.0), (-6.0, -3.5, 3.5, 6.0), (5.0, 15.0, 30.0), (0.0, 60.0)
    ):
        p = _pylons((ahead, side, "red"))
        position, quat = np.array([0.0, 0.0, -alt]), _quat(roll=roll)
        centre = cam.centre_ned(position, quat)
        r_cn = cam.rotation_camera_to_ned(quat)
        pix, ok = cam.project_camera((pyl.outline_points(p, 0, PLAIN) - centre) @ r_cn)
        o = (centre[:2] - p.base_ned[0, :2]).astype(np.float32)
        args = (np.float32(centre[2]), 25.0, PLAIN.pylon_style)
        box = pyl._window(pix, ok, rays_cam, r_cn.astype(np.float32), ppr, o, *args, (180, 320))
        full = pyl._cone_hits(cv2.transform(rays_cam, r_cn.astype(np.float32)), ppr, o, *args)[0]
        rows, cols = np.nonzero(full > 0)
        if rows.size == 0:
            continue
        straddling += int(not ok.all())
        assert box is not None, (ahead, side, alt, roll)
        y0, y1, x0, x1 = box
        assert rows.min() >= y0 and rows.max() < y1 and cols.min() >= x0 and cols.max() < x1, (ahead, side, alt, roll)
    assert straddling >= 3
