"""The one camera model of racepath: pinhole intrinsics, OpenCV lens distortion, mounting.

Frames (docs/architecture.md): world NED, body FRD, camera = OpenCV's (x right,
y down, z forward along the optical axis).  A camera is

* ``K`` (3x3) and the image size ``width`` x ``height`` [px]; pixel centres sit at
  integer coordinates (OpenCV), the image spans ``[-0.5, width - 0.5]``;
* a distortion ``model`` with its coefficients ``dist``:
  ``"pinhole"`` = OpenCV's standard model (``cv2.projectPoints``), 4, 5, 8 or 12
  coefficients ``k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4]]]``;
  ``"fisheye"`` = OpenCV's fisheye model (``cv2.fisheye.projectPoints``), ``k1..k4``;
* the mounting: ``rotation`` (3x3) takes camera-frame vectors to body FRD
  (its columns are the camera's x, y, z axes in body axes), and ``lever_arm``
  (3,) is the camera centre in body FRD from the centre of gravity [m];
* an optional rolling-shutter ``readout_time`` [s] (0 = global shutter).

:meth:`Camera.project` and :meth:`Camera.backproject` are vectorised numpy
implementations of OpenCV's formulas (tests compare them with cv2); the inverse
lens mapping is a Newton iteration, exact to ~1e-12 inside the lens' valid field.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.spatial.transform import Rotation

MODELS = ("pinhole", "fisheye")
PINHOLE_COEFFS = (4, 5, 8, 12)

# Columns: camera x (right), y (down), z (forward) expressed in body FRD, for a
# camera looking straight along the body x axis.
BODY_FROM_CV = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])

MIN_DEPTH = 1e-6  # m: points closer to the camera plane than this count as behind it
MAX_FIELD_ANGLE = np.radians(89.5)  # rad from the optical axis, hard cap of the valid field


def mount_rotation(roll_deg: float = 0.0, pitch_deg: float = 0.0, yaw_deg: float = 0.0) -> np.ndarray:
    """Camera -> body rotation of a camera tilted by aerospace angles relative to the body x axis.

    ``pitch_deg < 0`` tilts the optical axis down, ``yaw_deg > 0`` turns it to the
    right, ``roll_deg`` rolls the image; intrinsic z-y-x (yaw, pitch, roll) in FRD.
    """
    tilt = Rotation.from_euler("ZYX", [yaw_deg, pitch_deg, roll_deg], degrees=True).as_matrix()
    return tilt @ BODY_FROM_CV


def quaternion_to_matrix(quat_body_to_ned) -> np.ndarray:
    """R_B^NED (..., 3, 3) of scalar-first quaternions e = [e0 e1 e2 e3] (normalised here)."""
    q = np.asarray(quat_body_to_ned, dtype=float)
    flat = Rotation.from_quat(q.reshape(-1, 4), scalar_first=True).as_matrix()
    return flat.reshape(q.shape[:-1] + (3, 3))


def _as_array(value, shape, name) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape != shape or not np.all(np.isfinite(a)):
        raise ValueError(f"camera: '{name}' must be a finite array of shape {shape}, got {np.shape(value)}")
    return a


@dataclass(frozen=True, eq=False)
class Camera:
    width: int
    height: int
    K: np.ndarray
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    model: str = "pinhole"
    rotation: np.ndarray = field(default_factory=lambda: BODY_FROM_CV.copy())
    lever_arm: np.ndarray = field(default_factory=lambda: np.zeros(3))
    readout_time: float = 0.0

    def __post_init__(self):
        if self.model not in MODELS:
            raise ValueError(f"camera: unknown distortion model {self.model!r} (expected one of {MODELS})")
        if int(self.width) != self.width or int(self.height) != self.height or self.width < 2 or self.height < 2:
            raise ValueError(f"camera: image size must be positive integers, got {self.width}x{self.height}")
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        K = _as_array(self.K, (3, 3), "K")
        if K[0, 0] <= 0 or K[1, 1] <= 0 or K[0, 1] != 0 or K[1, 0] != 0 or np.any(K[2] != [0, 0, 1]):
            raise ValueError("camera: 'K' must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0 (no skew)")
        object.__setattr__(self, "K", K)
        dist = np.asarray(self.dist, dtype=float).ravel()
        allowed = (4,) if self.model == "fisheye" else PINHOLE_COEFFS
        if dist.size not in allowed or not np.all(np.isfinite(dist)):
            raise ValueError(
                f"camera: model {self.model!r} takes {' or '.join(map(str, allowed))} finite distortion "
                f"coefficients, got {dist.size}"
            )
        object.__setattr__(self, "dist", dist)
        rot = _as_array(self.rotation, (3, 3), "rotation")
        if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6) or np.linalg.det(rot) < 0:
            raise ValueError("camera: mounting 'rotation' must be a proper rotation matrix (camera -> body FRD)")
        object.__setattr__(self, "rotation", rot)
        object.__setattr__(self, "lever_arm", _as_array(self.lever_arm, (3,), "lever_arm"))
        if not (np.isfinite(self.readout_time) and self.readout_time >= 0):
            raise ValueError(f"camera: 'readout_time' must be >= 0 s, got {self.readout_time}")

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_fov(
        cls,
        size: tuple[int, int],
        hfov_deg: float,
        model: str = "pinhole",
        dist=None,
        rotation=None,
        lever_arm=(0.0, 0.0, 0.0),
        readout_time: float = 0.0,
    ) -> Camera:
        """Square-pixel camera whose horizontal field of view, edge to edge through the
        principal point (the image centre), is ``hfov_deg`` with the given lens distortion."""
        width, height = size
        if not 0.0 < hfov_deg < (180.0 if model == "fisheye" else 179.0):
            raise ValueError(f"camera: horizontal field of view {hfov_deg} deg out of range")
        if dist is None:
            dist = np.zeros(4 if model == "fisheye" else 5)
        half = np.radians(hfov_deg) / 2.0
        unit = cls(width, height, np.eye(3), dist, model)  # fx = 1: where the edge ray lands
        edge = unit._distort(np.array([[np.tan(half), 0.0]]), np.array([half]))[0, 0]
        if not edge > 0:
            raise ValueError(f"camera: lens distortion folds over before {hfov_deg / 2} deg")
        f = (width / 2.0) / edge
        K = np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])
        rotation = BODY_FROM_CV if rotation is None else rotation
        return cls(width, height, K, dist, model, rotation, lever_arm, readout_time)

    @classmethod
    def default(cls, size: tuple[int, int] = (1280, 720)) -> Camera:
        """The renderer's cockpit camera: a GoPro-like 110 deg (horizontal) fisheye lens on top
        of the canopy, 0.4 m aft of and 0.5 m above the centre of gravity (the lever-arm
        trap), its optical axis tilted 5 deg below the body x axis (about the cruise angle of
        attack, so it looks along the flight path); global shutter."""
        return cls.from_fov(
            size,
            110.0,
            model="fisheye",
            dist=[0.03, 0.004, -0.002, 0.0003],
            rotation=mount_rotation(pitch_deg=-5.0),
            lever_arm=(-0.4, 0.0, -0.5),
        )

    def resized(self, size: tuple[int, int]) -> Camera:
        """The same lens and mounting on an image of another size (K scaled about the pixel grid)."""
        sx, sy = size[0] / self.width, size[1] / self.height
        K = self.K.copy()
        K[0, :] *= sx
        K[1, :] *= sy
        K[0, 2] = (self.K[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (self.K[1, 2] + 0.5) * sy - 0.5
        return Camera(size[0], size[1], K, self.dist, self.model, self.rotation, self.lever_arm, self.readout_time)

    def to_dict(self) -> dict:
        """Calibration as plain JSON/YAML data (the contract of docs/architecture.md)."""
        return {
            "width": self.width,
            "height": self.height,
            "model": self.model,
            "K": self.K.tolist(),
            "dist": self.dist.tolist(),
            "mount": {"rotation": self.rotation.tolist(), "lever_arm": self.lever_arm.tolist()},
            "readout_time": self.readout_time,
        }

    @classmethod
    def from_dict(cls, data: dict) -> Camera:
        """Inverse of :meth:`to_dict`; raises ValueError naming the bad key.  ``mount`` may give
        ``rotation`` (3x3, camera -> body) or ``roll``/``pitch``/``yaw`` [deg] of the optical axis."""
        if not isinstance(data, dict):
            raise ValueError(f"camera: calibration must be a mapping, got {type(data).__name__}")
        known = {"width", "height", "model", "K", "dist", "mount", "readout_time"}
        for key in data:
            if key not in known:
                raise ValueError(f"camera: unknown key '{key}' (allowed: {', '.join(sorted(known))})")
        for key in ("width", "height", "K"):
            if key not in data:
                raise ValueError(f"camera: missing key '{key}'")
        mount = data.get("mount", {}) or {}
        if not isinstance(mount, dict):
            raise ValueError("camera: 'mount' must be a mapping")
        for key in mount:
            if key not in {"rotation", "lever_arm", "roll", "pitch", "yaw"}:
                raise ValueError(f"camera: unknown key 'mount.{key}'")
        if "rotation" in mount:
            rotation = mount["rotation"]
        else:
            rotation = mount_rotation(mount.get("roll", 0.0), mount.get("pitch", 0.0), mount.get("yaw", 0.0))
        model = data.get("model", "pinhole")
        return cls(
            data["width"],
            data["height"],
            data["K"],
            data.get("dist", [0.0] * (4 if model == "fisheye" else 5)),
            model,
            rotation,
            mount.get("lever_arm", (0.0, 0.0, 0.0)),
            float(data.get("readout_time", 0.0)),
        )

    # ------------------------------------------------------------------ lens
    @property
    def size(self) -> tuple[int, int]:
        return self.width, self.height

    def _distort(self, xy: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Normalised undistorted coordinates (..., 2) -> normalised distorted (..., 2).
        ``theta`` (...) is each ray's angle from the optical axis (used by the fisheye model)."""
        x, y = xy[..., 0], xy[..., 1]
        d = self.dist
        if self.model == "fisheye":
            # cv2.fisheye: theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)
            t2 = theta * theta
            theta_d = theta * (1.0 + t2 * (d[0] + t2 * (d[1] + t2 * (d[2] + t2 * d[3]))))
            r = np.hypot(x, y)
            scale = np.divide(theta_d, r, out=np.ones_like(r), where=r > 1e-12)
            return np.stack([x * scale, y * scale], axis=-1)
        k = np.zeros(12)
        k[: d.size] = d
        k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4 = k
        r2 = x * x + y * y
        r4 = r2 * r2
        r6 = r4 * r2
        radial = (1.0 + k1 * r2 + k2 * r4 + k3 * r6) / (1.0 + k4 * r2 + k5 * r4 + k6 * r6)
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) + s1 * r2 + s2 * r4
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y + s3 * r2 + s4 * r4
        return np.stack([xd, yd], axis=-1)

    def _radial_map(self, theta: np.ndarray) -> np.ndarray:
        """Distorted radius (normalised) of a ray at angle theta on the x axis."""
        t = np.asarray(theta, dtype=float)
        xy = np.stack([np.tan(t), np.zeros_like(t)], axis=-1)
        return self._distort(xy, t)[..., 0]

    @cached_property
    def max_field_angle(self) -> float:
        """Largest angle from the optical axis [rad] up to which the lens mapping is monotonic
        (a polynomial distortion model folds back beyond its calibrated field: points past
        this angle would land on wrong pixels, so project() flags them invalid)."""
        theta = np.linspace(0.0, MAX_FIELD_ANGLE, 4000)
        r = self._radial_map(theta)
        bad = np.nonzero(np.diff(r) <= 0.0)[0]
        return float(theta[bad[0]] if bad.size else MAX_FIELD_ANGLE)

    def _to_pixels(self, xd: np.ndarray) -> np.ndarray:
        K = self.K
        u = K[0, 0] * xd[..., 0] + K[0, 2]
        v = K[1, 1] * xd[..., 1] + K[1, 2]
        return np.stack([u, v], axis=-1)

    def project_camera(self, points_cam) -> tuple[np.ndarray, np.ndarray]:
        """Camera-frame points (..., 3) -> pixels (..., 2) and a mask (...) of points in front
        of the camera and inside the lens' valid field (pixels may still be off the image)."""
        p = np.asarray(points_cam, dtype=float)
        z = p[..., 2]
        rho = np.hypot(p[..., 0], p[..., 1])
        theta = np.arctan2(rho, z)
        valid = (z > MIN_DEPTH) & (theta < self.max_field_angle)
        zs = np.where(valid, z, 1.0)
        xy = p[..., :2] / zs[..., None]
        pix = self._to_pixels(self._distort(xy, np.where(valid, theta, 0.0)))
        return pix, valid

    def bearings(self, pixels) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (..., 2) -> unit bearing vectors (..., 3) in the camera frame, and a mask of
        pixels whose ray lies inside the lens' valid field (NaN bearings elsewhere)."""
        pix = np.asarray(pixels, dtype=float)
        K = self.K
        yd = (pix[..., 1] - K[1, 2]) / K[1, 1]
        xd = (pix[..., 0] - K[0, 2]) / K[0, 0]
        target = np.stack([xd, yd], axis=-1)
        if self.model == "fisheye":
            xy, ok = self._undistort_fisheye(target)
        else:
            xy, ok = self._undistort_pinhole(target)
        ray = np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], axis=-1)
        ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
        ok &= np.arccos(np.clip(ray[..., 2], -1.0, 1.0)) < self.max_field_angle
        ray[~ok] = np.nan
        return ray, ok

    def _undistort_fisheye(self, target):
        """Solve theta_d(theta) = |target| for theta by Newton's method (monotonic in the field)."""
        d = self.dist
        rd = np.hypot(target[..., 0], target[..., 1])
        theta = np.minimum(rd, self.max_field_angle)
        for _ in range(30):
            t2 = theta * theta
            f = theta * (1.0 + t2 * (d[0] + t2 * (d[1] + t2 * (d[2] + t2 * d[3])))) - rd
            df = 1.0 + t2 * (3 * d[0] + t2 * (5 * d[1] + t2 * (7 * d[2] + t2 * 9 * d[3])))
            step = f / np.where(np.abs(df) > 1e-12, df, 1e-12)
            theta = np.clip(theta - step, 0.0, self.max_field_angle)
            if np.all(np.abs(step) < 1e-14):
                break
        t2 = theta * theta
        residual = theta * (1.0 + t2 * (d[0] + t2 * (d[1] + t2 * (d[2] + t2 * d[3])))) - rd
        ok = np.abs(residual) < 1e-9
        scale = np.divide(np.tan(theta), rd, out=np.ones_like(rd), where=rd > 1e-12)
        return target * scale[..., None], ok

    def _undistort_pinhole(self, target):
        """Solve distort(x) = target by damped 2-D Newton with a finite-difference Jacobian."""
        xy = target.copy()
        h = 1e-7
        ex = np.array([h, 0.0])
        ey = np.array([0.0, h])
        zero = np.zeros(xy.shape[:-1])
        for _ in range(50):
            # the point and its four finite-difference neighbours in one call (elementwise: the same values)
            d = self._distort(np.stack([xy, xy + ex, xy - ex, xy + ey, xy - ey]), zero)
            f = d[0] - target
            jx = (d[1] - d[2]) / (2 * h)
            jy = (d[3] - d[4]) / (2 * h)
            det = jx[..., 0] * jy[..., 1] - jy[..., 0] * jx[..., 1]
            det = np.where(np.abs(det) > 1e-12, det, 1e-12)
            dx = (jy[..., 1] * f[..., 0] - jy[..., 0] * f[..., 1]) / det
            dy = (-jx[..., 1] * f[..., 0] + jx[..., 0] * f[..., 1]) / det
            step = np.stack([dx, dy], axis=-1)
            norm = np.linalg.norm(step, axis=-1, keepdims=True)
            step *= np.minimum(1.0, 0.5 / np.maximum(norm, 1e-300))  # damp wild first steps
            xy = xy - step
            if np.all(norm < 1e-14):
                break
        ok = np.all(np.abs(self._distort(xy, zero) - target) < 1e-9, axis=-1)
        return xy, ok

    # ------------------------------------------------------------------ pose
    def rotation_camera_to_ned(self, quat_body_to_ned) -> np.ndarray:
        """R (..., 3, 3) taking camera-frame vectors to NED for body attitudes e (..., 4)."""
        return quaternion_to_matrix(quat_body_to_ned) @ self.rotation

    def centre_ned(self, position_ned, quat_body_to_ned) -> np.ndarray:
        """Camera centre in NED (..., 3): the CG position plus the lever arm rotated to NED."""
        r_bn = quaternion_to_matrix(quat_body_to_ned)
        return np.asarray(position_ned, dtype=float) + r_bn @ self.lever_arm

    def to_camera(self, points_ned, position_ned, quat_body_to_ned) -> np.ndarray:
        """NED points -> camera-frame points.  Points (P, 3) with one pose ((3,), (4,)) give
        (P, 3); with F poses ((F, 3), (F, 4)) they give (F, P, 3)."""
        pts = np.asarray(points_ned, dtype=float)
        r_cn = self.rotation_camera_to_ned(quat_body_to_ned)  # (..., 3, 3)
        c = self.centre_ned(position_ned, quat_body_to_ned)  # (..., 3)
        if c.ndim > 1:
            return np.einsum("fji,fpj->fpi", r_cn, pts[None, :, :] - c[:, None, :])
        return (pts - c) @ r_cn  # row-wise R^T (p - c)

    def project(self, points_ned, position_ned, quat_body_to_ned) -> tuple[np.ndarray, np.ndarray]:
        """NED points (P, 3) seen from the aircraft pose -> pixels and in-front/valid mask.

        ``position_ned`` is the CG position (3,) or (F, 3), ``quat_body_to_ned`` the
        attitude e (4,) or (F, 4) (scalar first, body -> NED).  Returns pixels (P, 2) and
        mask (P,), or (F, P, 2) and (F, P) for F poses."""
        return self.project_camera(self.to_camera(points_ned, position_ned, quat_body_to_ned))

    def backproject(self, pixels, quat_body_to_ned) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (P, 2) -> unit bearings in NED: (P, 3) for one attitude (4,), (F, P, 3) for
        (F, 4); and the valid mask (P,).  Rays start at :meth:`centre_ned`."""
        bearings, ok = self.bearings(pixels)
        r_cn = self.rotation_camera_to_ned(quat_body_to_ned)
        if r_cn.ndim > 2:
            return np.einsum("fij,pj->fpi", r_cn, bearings), ok
        return bearings @ r_cn.T, ok

    def pixel_grid(self, step: int = 1) -> np.ndarray:
        """Pixel centres (H', W', 2) of the image, every ``step``-th pixel."""
        u, v = np.meshgrid(np.arange(0, self.width, step, dtype=float), np.arange(0, self.height, step, dtype=float))
        return np.stack([u, v], axis=-1)

    def field_of_view(self) -> tuple[float, float]:
        """Horizontal and vertical field of view [deg] through the principal point, edge to edge."""
        K = self.K
        edges = np.array([[-0.5, K[1, 2]], [self.width - 0.5, K[1, 2]], [K[0, 2], -0.5], [K[0, 2], self.height - 0.5]])
        b, _ = self.bearings(edges)
        h = np.degrees(np.arccos(np.clip(b[0] @ b[1], -1, 1)))
        v = np.degrees(np.arccos(np.clip(b[2] @ b[3], -1, 1)))
        return float(h), float(v)
