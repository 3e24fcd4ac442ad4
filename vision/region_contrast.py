"""Paint-agnostic candidates of telemetry-guided detection: inside a predicted pylon's search region, the thin
objects in contrast with their local background, whatever their colour.

The colour windows (vision.params) know the paints they were measured on; a pylon of another hue (an
orange-red at 17 deg, a cyan-blue inside the water's hue, a white pylon with thin bands) gives them fragments
or nothing.  Where telemetry says a pylon of known height and width must stand and the colour windows found
no whole sighting of it, the region is searched with the generic detector's test (vision.generic: the
thin-object contrast ``2x - open - close`` in Y, Cb and Cr across the image of the world horizontal,
thresholded at the region's own median contrast + 4 robust sigma, floor 4 sigma of the sensor noise), every
blob named the predicted pylon's colour.  Paint plays no part; the shape (elongation, fill, verticality:
vision.detect.score_blob) and the guided geometry (vision.guide.judge: on the water plane, angular height
consistent with the predicted range, azimuth in the region) decide, and only a *whole* sighting is kept (a
part found by contrast alone says only that something stands there: a mast, a buoy).

The region is searched at the pyramid levels up to the first where the pylon's base, at the near end of
its predicted range (``range - k sigma``), is thin (<= 4 level px: the opening's line of 5 level px removes
it) and padded by that line so the morphology sees background on both sides.  A region is searched only
where the position is trusted (which pylon it is comes from the position).  Blobs cut by the searched crop's
edge inside the frame are dropped.  Where the pylon lies wholly inside the image (``Prediction.inside``: both
ends measurable) only blobs not touching the image edge are kept (judged whole: water plane, size, azimuth);
where a predicted end is outside the image (the pylon near, leaving the image: the last frames before the
passage) only blobs cut by the image edge are kept, judged on their azimuth alone as a colour blob cut so is.
No new tunable: the generic detector's and the guide's.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from vision.detect import Blob, _overlap
from vision.generic import GenericParams, generic_blobs
from vision.guide import Prediction
from vision.params import DetectorParams, GuideParams
from vision.planes import Planes


def _levels(base_px: float, gp: GenericParams) -> tuple[int, ...]:
    """The pyramid levels up to the first where a base ``base_px`` wide is thin (< the opening's line)."""
    lv = sorted(gp.levels)
    top = next((s for s in lv if (gp.square - 1) * s >= base_px), lv[-1])
    return tuple(s for s in lv if s <= top)


def _shifted(b: Blob, dx: float, dy: float) -> Blob:
    d = np.array([dx, dy])
    x0, y0, x1, y1 = b.box
    return replace(b, points=b.points + d, box=(x0 + dx, y0 + dy, x1 + dx, y1 + dy), centre=b.centre + d,
                   centre_line=b.centre_line + d, ends=None if b.ends is None else b.ends + d)


def region_blobs(planes: Planes, pred: Prediction, which, camera, view, p: DetectorParams, guide: GuideParams,
                 gp: GenericParams | None = None) -> list[Blob]:
    """Paint-agnostic blobs (full-resolution pixels) of the predicted pylons ``which`` (indices into ``pred``),
    each named its pylon's colour; overlapping blobs of neighbouring regions deduplicated (the longest kept)."""
    gp = gp or GenericParams()
    h2, w2 = planes.cb.shape
    fx = float(camera.K[0, 0])
    out: list[Blob] = []
    for j in which:
        near = max(pred.range[j] - guide.gate_sigmas * pred.sigma_range[j], guide.min_range)
        levels = _levels(fx * 2.0 * pred.radius[j] / near, gp)
        pad = gp.square * levels[-1]
        x0, y0, x1, y1 = pred.box[j]
        # even corners (the 4:2:0 chroma pixel), clipped to the frame
        cx0, cy0 = (max(int(np.floor(v - pad)) // 2 * 2, 0) for v in (x0, y0))
        cx1, cy1 = min(int(np.ceil(x1 + pad)) // 2 * 2 + 2, 2 * w2), min(int(np.ceil(y1 + pad)) // 2 * 2 + 2, 2 * h2)
        if cx1 - cx0 < 4 or cy1 - cy0 < 4:
            continue
        crop = Planes(planes.y[cy0:cy1, cx0:cx1], planes.cb[cy0 // 2 : cy1 // 2, cx0 // 2 : cx1 // 2],
                      planes.cr[cy0 // 2 : cy1 // 2, cx0 // 2 : cx1 // 2], planes.full_range)
        centre = np.array([[0.5 * (x0 + x1), 0.5 * (y0 + y1)]])
        down = view.vertical_at(centre)[0]
        horizontal = np.array([-down[1], down[0]])
        found = generic_blobs(crop, (), p, horizontal, replace(gp, levels=levels), any_colour=pred.colour[j])
        cw, ch = cx1 - cx0, cy1 - cy0
        for b in found:
            # within one segmentation pixel of a crop edge inside the frame: cut by the crop, not by the image
            bx0, by0, bx1, by1 = b.box
            t = b.pixel
            if ((cx0 > 0 and bx0 <= t - 0.5) or (cy0 > 0 and by0 <= t - 0.5)
                    or (cx1 < 2 * w2 and bx1 >= cw - t - 0.5) or (cy1 < 2 * h2 and by1 >= ch - t - 0.5)):
                continue
            # a pylon wholly inside the image shows whole; one whose predicted end is outside it is cut by the
            # image edge (its blob touches it) and is judged on its azimuth, as a colour blob cut so is
            if b.touches_border != bool(pred.inside[j]):
                out.append(_shifted(b, cx0, cy0))
    out.sort(key=lambda b: -b.length)
    kept: list[Blob] = []
    for b in out:
        if not any(_overlap(k.box, b.box) > 0.5 for k in kept):
            kept.append(b)
    return kept
