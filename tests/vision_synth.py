"""A minimal drawn cockpit view for the vision tests: pylons projected through vision.camera.

Not the renderer (vision.render): flat sky and water, banded tapered pylons drawn as
projected frusta, optional distractors, a straight constant-speed flight with a fixed
attitude.  Small and exact, so that timing can be checked against analytic truth.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import av
import cv2
import numpy as np

from vision.camera import Camera
from vision.geometry import rotation_from_euler

PAINT_BGR = {"red": (26, 28, 209), "blue": (199, 92, 15), "white": (237, 237, 237), "dark": (33, 31, 33)}
BANDS = ((0.0, 0.06, "dark"), (0.06, 0.30, None), (0.30, 0.36, "white"), (0.36, 0.60, None),
         (0.60, 0.66, "white"), (0.66, 0.92, None), (0.92, 1.0, "white"))
SKY_BGR = (225, 205, 185)  # hazy sky: hue ~210 deg, saturation 0.18
WATER_BGR = (120, 104, 86)  # grey-blue water: saturation 0.28


@dataclass(frozen=True)
class Flight:
    """Straight flight at constant speed along ``heading``; the CG crosses north = 0 at t_cross."""

    t_cross: float = 1.2
    speed: float = 90.0  # [m/s]
    heading: float = 0.0  # [rad] flight direction from north
    lateral: float = 2.0  # [m] east offset of the track at the gate (heading 0)
    altitude: float = 12.0  # [m]
    roll: float = 0.35  # [rad]
    pitch: float = 0.04  # [rad]
    yaw_offset: float = 0.03  # [rad] nose off the flight direction (sideslip / crab)

    def position(self, t):
        t = np.asarray(t, dtype=float)
        n = np.array([np.cos(self.heading), np.sin(self.heading)])
        r = np.array([-n[1], n[0]])
        ne = (self.speed * (t - self.t_cross))[..., None] * n + self.lateral * r
        return np.concatenate([ne, np.full(t.shape + (1,), -self.altitude)], axis=-1)

    def rpy(self, t):
        return self.roll, self.pitch, self.heading + self.yaw_offset


@dataclass(frozen=True)
class Gate:
    id: str
    colour: str
    left: tuple[float, float]  # north, east of the left pylon base
    right: tuple[float, float]
    height: float = 25.0


@dataclass
class Scene:
    camera: Camera
    gates: list[Gate]
    flight: Flight
    distractors: bool = True
    base_radius: float = 2.5
    top_radius: float = 0.5
    _rays: np.ndarray = field(default=None, init=False, repr=False)

    def sky_mask(self, r_cn):
        if self._rays is None:
            grid = self.camera.pixel_grid(4)
            self._rays, _ = self.camera.bearings(grid.reshape(-1, 2))
        down = np.nan_to_num(self._rays @ r_cn.T)[:, 2]
        h4, w4 = len(range(0, self.camera.height, 4)), len(range(0, self.camera.width, 4))
        small = (down < 0).reshape(h4, w4).astype(np.uint8)
        return cv2.resize(small, (self.camera.width, self.camera.height), interpolation=cv2.INTER_NEAREST) > 0

    def draw(self, t: float) -> tuple[np.ndarray, list[tuple[str, int, tuple[float, float, float, float]]]]:
        """BGR image at time t and the truth boxes (gate id, pylon index, x0 y0 x1 y1) of visible pylons."""
        cam = self.camera
        pos = self.flight.position(t)
        r_bn = rotation_from_euler(*self.flight.rpy(t))
        r_cn = r_bn @ cam.rotation
        centre = pos + r_bn @ cam.lever_arm
        img = np.empty((cam.height, cam.width, 3), np.uint8)
        img[:] = WATER_BGR
        img[self.sky_mask(r_cn)] = SKY_BGR
        if self.distractors:
            self._draw_distractors(img, centre, r_cn)
        boxes = []
        pylons = [(g, k, p) for g in self.gates for k, p in enumerate((g.left, g.right))]
        pylons.sort(key=lambda x: -np.hypot(x[2][0] - centre[0], x[2][1] - centre[1]))  # far first
        for g, k, (pn, pe) in pylons:
            box = self._draw_pylon(img, centre, r_cn, np.array([pn, pe]), g.height, g.colour)
            if box is not None:
                boxes.append((g.id, k, box))
        return img, boxes

    def _project(self, pts_ned, centre, r_cn):
        cam_pts = (pts_ned - centre) @ r_cn
        return self.camera.project_camera(cam_pts)

    def _draw_pylon(self, img, centre, r_cn, base_ne, height, colour):
        ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        xs = []
        for lo, hi, paint in BANDS:
            bgr = PAINT_BGR[paint or colour]
            n_sub = max(1, int(np.ceil((hi - lo) * height / 1.0)))
            for s in range(n_sub):
                f0, f1 = lo + (hi - lo) * s / n_sub, lo + (hi - lo) * (s + 1) / n_sub
                ring = []
                for f in (f0, f1):
                    r = self.base_radius + (self.top_radius - self.base_radius) * f
                    ring.append(np.stack([base_ne[0] + r * np.cos(ang), base_ne[1] + r * np.sin(ang),
                                          np.full_like(ang, -f * height)], axis=1))
                pix, ok = self._project(np.concatenate(ring), centre, r_cn)
                if ok.sum() < 3:
                    continue
                hull = cv2.convexHull(pix[ok].astype(np.float32))
                cv2.fillConvexPoly(img, np.round(hull * 16).astype(np.int32), bgr, lineType=cv2.LINE_AA, shift=4)
                xs.append(pix[ok])
        if not xs:
            return None
        allp = np.concatenate(xs)
        x0, y0 = np.clip(allp.min(axis=0), 0, None)
        x1, y1 = np.minimum(allp.max(axis=0), [self.camera.width - 1, self.camera.height - 1])
        if x1 <= x0 or y1 <= y0:
            return None
        return float(x0), float(y0), float(x1), float(y1)

    def _draw_distractors(self, img, centre, r_cn):
        """A red roof (wide, flat), a blue boat (small, flat) and a white glare spot."""
        for ne, size, colour in (((420.0, 180.0), (30.0, 6.0), "red"), ((300.0, -60.0), (10.0, 2.0), "blue")):
            half = size[0] / 2
            corners = np.array([[ne[0] - size[1], ne[1] - half, 0.0], [ne[0] - size[1], ne[1] + half, 0.0],
                                [ne[0], ne[1] + half, -size[1]], [ne[0], ne[1] - half, -size[1]]])
            pix, ok = self._project(corners, centre, r_cn)
            if ok.all():
                cv2.fillConvexPoly(img, np.round(pix).astype(np.int32), PAINT_BGR[colour])
        cv2.circle(img, (int(self.camera.width * 0.8), int(self.camera.height * 0.15)), 18, (250, 250, 250), -1)


def encode(frames, path, fps=30.0):
    """Write BGR frames as H.264 (yuv420p, no B-frames); PTS = index / fps."""
    out = av.open(str(path), "w")
    stream = out.add_stream("libx264", rate=int(round(fps)))
    h, w = frames[0].shape[:2]
    stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
    stream.options = {"bf": "0", "preset": "ultrafast", "crf": "20"}
    for img in frames:
        for pkt in stream.encode(av.VideoFrame.from_ndarray(img, format="bgr24")):
            out.mux(pkt)
    for pkt in stream.encode():
        out.mux(pkt)
    out.close()


def camera_crossing(flight: Flight, camera: Camera) -> float:
    """Time the camera centre crosses the gate line north = 0 (flight heading 0)."""
    r_bn = rotation_from_euler(*flight.rpy(0.0))
    lever = r_bn @ camera.lever_arm
    return flight.t_cross - lever[0] / flight.speed
