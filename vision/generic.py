"""The generic pylon detector (no telemetry, no paint model): tall, thin objects in strong local contrast
with their background, banded or solid, whatever their paint.

A pylon is thin: at the image scale where its widest part (the base) is a few pixels, a morphological
opening with a square a little wider than that removes it, and a closing of a thin dark object does too.
So ``2 x - open(x) - close(x)`` (:func:`thin_contrast`) is the object's contrast with its local background,
signed, in any direction (the camera's roll is not known), and zero on smooth sky and water. It is taken in
Y, Cb and Cr: a white segment differs from the sky in luma, a blue one from the blue water in luma and Cb,
a red one in Cr; the YCbCr distance of the three (as the whole-pylon walk measures contrast,
vision.extent) is thresholded at max(``min_contrast_dn``, the frame's noise + 4 sigma). One image pyramid
level per octave of pylon width (segmentation pixels of 2, 4, 8, 16, 32 full-resolution px) finds the
thin far pylons and the wide near ones; a pylon is whole at the level where its base fits the square, and
the longest of the overlapping blobs of all levels is kept.

The colour of a blob is the direction of its chroma contrast with the background, taken over its
chromatic pixels only (own chroma >= ``min_chroma_dn``): a white segment or a white boat does not vote,
a far pylon mixed with the blue water keeps the direction of its paint; where that contrast is under
``min_contrast_dn`` (a blue pylon in shade over blue water differs from it in luma only) the direction of
the chromatic pixels' own chroma. It is the nearest of the track's
colours (named sRGB colours -> Cb/Cr direction) within ``max_hue_error``; a blob without chromatic pixels
or of another hue (a green tree, a yellow buoy) is no pylon. Shape (elongation, fill), the tilt from the
vertical once the roll is known and the base below the top are judged by the caller (vision.stage), the
pairs by the gate widths (vision.pylon_tracks), the passages by their looming (vision.passages).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from vision.detect import Blob, _overlap, describe_blob, score_blob
from vision.params import DetectorParams
from vision.planes import _C_LUT, _Y_LUT, Planes

# sRGB of the colour names a track may give its gates (gates.yaml `colour`); their Cb/Cr direction is the hue
NAMED_SRGB = {
    "red": (255, 0, 0), "blue": (0, 0, 255), "green": (0, 160, 0), "yellow": (255, 255, 0),
    "orange": (255, 128, 0), "magenta": (255, 0, 255), "purple": (128, 0, 160), "cyan": (0, 255, 255),
}


@dataclass(frozen=True)
class GenericParams:
    """Tunables of the generic detector (units in the comments; derivations in the module docstring)."""

    levels: tuple[int, ...] = (2, 4, 8, 16, 32, 64)  # [full-res px] segmentation pixel of each pyramid level: one
    #                                              octave of pylon width each, 2-300 px at the base
    square: int = 5  # [level px] opening/closing line: objects up to 4 level px wide are thin at that level; the
    #                  gap between the pylons of a gate (>= 2 base widths seen face-on) is not bridged
    min_contrast_dn: float = 8.0  # [DN] YCbCr contrast floor: 4 sigma of the 2 DN sensor noise
    noise_sigmas: float = 4.0  # ... or the frame's median contrast + this many robust sigma (compression, waves)
    min_chroma_dn: float = 12.0  # [DN] own chroma of a chromatic pixel: a saturated paint has > 40, white < 6
    min_chromatic: float = 0.1  # fraction of a blob's pixels that must be chromatic (banded: ~1/3 coloured)
    max_hue_error: float = 45.0  # [deg] Cb/Cr direction off the named colour's (the six primaries are 60 apart;
    #                              a renderer's or a fabric's blue is ~20 deg off sRGB blue)
    min_taper: float = 1.2  # wide end / narrow end of a resolved blob: a cone of top/base 0.2 measures ~2.7, a
    #                         mast or a tower 1.0; ends narrower than ``resolved_px`` are not judged (blur)
    resolved_px: float = 4.0  # [level px] narrow-end width from which the taper is measured
    min_level_rows: int = 10  # a level is used while its image has this many rows: a near pylon cut by the image
    #                           edge (base >= 4 level px) spans >= 2/3 of the frame's height, ~ 7 of them
    tall_px: int = 5  # [level px] the mask is opened with a line this long along the vertical (roll known):
    #                   streaks shorter than that along it (ripples, wakes, a shore line, the horizon) are no
    #                   pylon and would join the pylons that stand on them; the shortest pylon reported
    #                   (DetectorParams.min_length, 12 px) is 6 px of the finest level


def colour_directions(colours) -> dict[str, float]:
    """Cb/Cr angle [rad] (atan2(Cr - 128, Cb - 128)) of each known colour name among ``colours``."""
    out = {}
    for name in colours:
        if name in NAMED_SRGB:
            r, g, b = NAMED_SRGB[name]
            ycc = cv2.cvtColor(np.uint8([[[b, g, r]]]), cv2.COLOR_BGR2YCrCb)[0, 0].astype(float)
            out[name] = float(np.arctan2(ycc[1] - 128.0, ycc[2] - 128.0))
    return out


def across_kernel(square: int, horizontal: np.ndarray | None) -> np.ndarray:
    """Structuring element of the thin-object contrast: a line of ``square`` px along the image of the world
    horizontal (a vertical pylon is thin across it; the horizon, a shore, a wake or a roof line along it are
    not, and do not join the pylons standing on them), or a square when the roll is not known yet."""
    if horizontal is None:
        return cv2.getStructuringElement(cv2.MORPH_RECT, (square, square))
    return _line(square, horizontal)


def thin_contrast(img: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed contrast of the objects thinner than the structuring element ``k`` with their background,
    2x - open - close, and that background (float32).  On a thin bright object the opening is the background
    and the closing the object itself (a thin dark one: the other way round), so the contrast is x - background
    there and ~ 0 on smooth areas; the background is whichever of the two is farther from x."""
    x = img.astype(np.float32)
    opened = cv2.morphologyEx(img, cv2.MORPH_OPEN, k).astype(np.float32)
    closed = cv2.morphologyEx(img, cv2.MORPH_CLOSE, k).astype(np.float32)
    return 2.0 * x - opened - closed, np.where(x - opened >= closed - x, opened, closed)


def _pyramid(planes: Planes, levels):
    """(level px, Y, Cb, Cr) at each level, full range: the 4:2:0 chroma resolution first, then halved."""
    y, cb, cr = planes.y, planes.cb, planes.cr
    if not planes.full_range:
        y, cb, cr = cv2.LUT(y, _Y_LUT), cv2.LUT(cb, _C_LUT), cv2.LUT(cr, _C_LUT)
    h2, w2 = cb.shape
    y = cv2.resize(y[: 2 * h2, : 2 * w2], (w2, h2), interpolation=cv2.INTER_AREA)
    out, scale = [], 2
    for lv in sorted(levels):
        while scale < lv:
            if min(y.shape) < 4:
                return out
            y, cb, cr = (cv2.pyrDown(c) for c in (y, cb, cr))
            scale *= 2
        out.append((scale, y, cb, cr))
    return out


def contrast_mask(y, cb, cr, gp: GenericParams, k: np.ndarray):
    """Mask (uint8 0/255) of the thin objects in contrast at one level, its threshold [DN], the Cb and Cr
    contrast and the background (Y, Cb, Cr)."""
    (sy, by), (sb, bb), (sr, br) = (thin_contrast(c, k) for c in (y, cb, cr))
    mag = cv2.magnitude(sy, cv2.magnitude(sb, sr))
    sub = mag[::4, ::4]
    med = float(np.median(sub))
    thr = max(gp.min_contrast_dn, med + gp.noise_sigmas * 1.4826 * float(np.median(np.abs(sub - med))))
    return (mag >= thr).astype(np.uint8) * 255, thr, sb, sr, (by, bb, br)


def _refined(fine, labels: np.ndarray, label: int, box, scale: int, background, thr: float, along: np.ndarray):
    """The outline of a component found at a coarse level, at the 4:2:0 chroma resolution: the fine pixels
    that differ from the coarse level's background (interpolated) by the level's threshold, inside the
    component (whose coarse edge pixels, half covered, pass the threshold too) grown by one coarse pixel with
    ``along`` (a 3 px line along the vertical; not grown when the roll is unknown), opened by 3x3 fine pixels
    (water ripples and waves are contrast at the fine scale only).
    (contour (n, 2) in fine pixels, area [fine px]) or None."""
    f = scale // 2
    x0, y0, w, h = box
    gx0, gy0 = max(x0 - 1, 0), max(y0 - 1, 0)
    gx1, gy1 = min(x0 + w + 1, labels.shape[1]), min(y0 + h + 1, labels.shape[0])
    fx0, fy0, fx1, fy1 = gx0 * f, gy0 * f, min(gx1 * f, fine[0].shape[1]), min(gy1 * f, fine[0].shape[0])
    size = (gx1 - gx0) * f, (gy1 - gy0) * f
    dist = np.zeros((fy1 - fy0, fx1 - fx0), np.float32)
    for img, bg in zip(fine, background, strict=True):
        b = cv2.resize(bg[gy0:gy1, gx0:gx1], size, interpolation=cv2.INTER_LINEAR)[: fy1 - fy0, : fx1 - fx0]
        dist += (img[fy0:fy1, fx0:fx1].astype(np.float32) - b) ** 2
    # the thin top of a cone fades at the level where its base is thin: look one coarse pixel further along the axis
    grown = cv2.dilate((labels[gy0:gy1, gx0:gx1] == label).astype(np.uint8), along)
    inside = cv2.resize(grown, size, interpolation=cv2.INTER_NEAREST)[: fy1 - fy0, : fx1 - fx0]
    mask = ((dist >= thr * thr) & (inside > 0)).astype(np.uint8)  # |x - background| >= thr, as at the level
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))  # texture finer than the object
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n < 2:
        return None
    i = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    cs, _ = cv2.findContours((labels == i).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    return max(cs, key=len).reshape(-1, 2).astype(float) + [fx0, fy0], float(stats[i, cv2.CC_STAT_AREA])


def _line(length: int, direction) -> np.ndarray:
    k = np.zeros((length, length), np.uint8)
    c = (length - 1) / 2.0
    d = np.asarray(direction, dtype=float) * c
    cv2.line(k, (int(round(c - d[0])), int(round(c - d[1]))), (int(round(c + d[0])), int(round(c + d[1]))), 1)
    return k


def _label_colours(labels, n, cb, cr, sb, sr, directions: dict[str, float], gp: GenericParams):
    """Per component label: the colour name (or None) from its chromatic pixels' chroma contrast."""
    own = np.hypot(cb.astype(np.float32) - 128.0, cr.astype(np.float32) - 128.0)
    chromatic = (own >= gp.min_chroma_dn).ravel()
    lab = labels.ravel()
    total = np.bincount(lab, minlength=n)
    count = np.bincount(lab, weights=chromatic, minlength=n)
    sum_b = np.bincount(lab, weights=sb.ravel() * chromatic, minlength=n)
    sum_r = np.bincount(lab, weights=sr.ravel() * chromatic, minlength=n)
    own_b = np.bincount(lab, weights=(cb.astype(np.float32).ravel() - 128.0) * chromatic, minlength=n)
    own_r = np.bincount(lab, weights=(cr.astype(np.float32).ravel() - 128.0) * chromatic, minlength=n)
    # the hue of the paint's contrast with its background; an object that differs from it in luma only (a blue
    # pylon in shade over blue water) has the background's hue: its own
    contrasted = np.hypot(sum_r, sum_b) / np.maximum(count, 1) >= gp.min_contrast_dn
    angle = np.where(contrasted, np.arctan2(sum_r, sum_b), np.arctan2(own_r, own_b))
    names = list(directions)
    out: list[str | None] = [None] * n
    if not names:
        return out
    ref = np.array([directions[c] for c in names])
    err = np.abs(np.angle(np.exp(1j * (angle[:, None] - ref[None, :]))))
    best = np.argmin(err, axis=1)
    ok = (count >= gp.min_chromatic * np.maximum(total, 1)) & (err[np.arange(n), best] <= np.radians(gp.max_hue_error))
    for i in np.nonzero(ok)[0]:
        out[int(i)] = names[int(best[i])]
    return out


def generic_blobs(planes: Planes, colours, p: DetectorParams, horizontal: np.ndarray | None = None,
                  gp: GenericParams | None = None, any_colour: str | None = None) -> list[Blob]:
    """Blobs of every thin object in contrast whose chroma is one of ``colours``, in full-resolution pixels,
    overlapping blobs of the pyramid levels deduplicated (the longest kept).  ``horizontal``: the unit image
    direction of the world horizontal (from the last frame's roll), None when unknown.  ``any_colour``: paint
    unknown (the telemetry-guided fallback, vision.region_contrast): every thin object in contrast is a blob
    of that name, whatever its chroma (a white pylon, one of the water's hue)."""
    gp = gp or GenericParams()
    k = across_kernel(gp.square, horizontal)
    down = None if horizontal is None else np.array([-horizontal[1], horizontal[0]])
    tall = None if down is None else _line(gp.tall_px, down)
    along = np.ones((1, 1), np.uint8) if down is None else _line(3, down)
    min_cos = np.cos(np.radians(p.max_tilt))
    directions = colour_directions(colours)
    size = (planes.shape[1], planes.shape[0])
    blobs, levels = [], []
    pyramid = _pyramid(planes, gp.levels)
    fine = pyramid[0][1:] if pyramid and pyramid[0][0] == 2 else None
    for scale, y, cb, cr in pyramid:
        # orientation-free (roll unknown), the square responds to the horizon's step too: at a level under ~4
        # squares tall every square holds it, so such levels need twice the rows
        if y.shape[0] < gp.min_level_rows * (1 if down is not None else 2):
            break
        mask, thr, sb, sr, background = contrast_mask(y, cb, cr, gp, k)
        if tall is not None:
            mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, tall)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        names = ([any_colour] * n if any_colour is not None
                 else _label_colours(labels, n, cb, cr, sb, sr, directions, gp))
        long_side = np.maximum(stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT]) * scale
        for i in range(1, n):
            if names[i] is None or long_side[i] < p.min_length or stats[i, cv2.CC_STAT_AREA] * scale**2 < p.min_area:
                continue
            x0, y0, w, h = (int(v) for v in stats[i, :4])
            if scale > 2 and fine is not None:  # the outline at the chroma resolution, not the coarse pixels'
                found = _refined(fine, labels, i, (x0, y0, w, h), scale, background, thr, along)
                if found is None:
                    continue
                contour, area, pix = found[0] * 2 + 0.5, found[1] * 4.0, 2
            else:
                sub = (labels[y0 : y0 + h, x0 : x0 + w] == i).astype(np.uint8)
                cs, _ = cv2.findContours(sub, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
                c = max(cs, key=len).reshape(-1, 2).astype(float)
                contour = (c + [x0, y0]) * scale + 0.5 * scale - 0.5
                area, pix = float(stats[i, cv2.CC_STAT_AREA]) * scale**2, scale
            blob = describe_blob(names[i], contour, size, p, area, pix)
            if blob is None or (down is not None and abs(float(blob.axis @ down)) < min_cos):
                continue  # along the horizon (its staircase, a shore, a wake): the roll is known within max_tilt
            # paint unknown (the guided fallback): the taper is not judged - a mast is told from a pylon there by the
            # guide's geometry (standing on the water, its angular height at the predicted range), and a near pylon
            # whose white top or dark skirt has the background's contrast measures ~ 1.1 (hues-solid-1080p, 35 m)
            if (any_colour is not None or _tapered(blob, pix, gp)) and score_blob(blob, p, None) > 0.0:
                blobs.append(blob)
                levels.append(scale)
    return _finest(blobs, levels)


def _finest(blobs: list[Blob], levels: list[int], shortfall: float = 0.1) -> list[Blob]:
    """One blob per object found at several levels (same colour, boxes overlapping by half the smaller one,
    vision.detect._overlap): the finest level's - its outline is the most precise - among those within
    ``shortfall`` of the longest's length (a coarser level sees the thin top a finer one loses; 0.1 as the
    whole-pylon walk's incompleteness, vision.params.GuideParams.shortfall)."""
    order = sorted(range(len(blobs)), key=lambda i: -blobs[i].length)
    groups: list[list[int]] = []
    for i in order:
        for g in groups:
            if blobs[g[0]].colour == blobs[i].colour and _overlap(blobs[g[0]].box, blobs[i].box) > 0.5:
                g.append(i)
                break
        else:
            groups.append([i])
    out = []
    for g in groups:
        whole = [i for i in g if blobs[i].length >= (1.0 - shortfall) * blobs[g[0]].length]
        out.append(blobs[min(whole, key=lambda i: levels[i])])
    return out


def _tapered(blob: Blob, scale: int, gp: GenericParams) -> bool:
    """A resolved blob (narrow end >= ``resolved_px`` level px) must taper; a blob cut by the image edge may
    show only a part of the cone and is not judged."""
    if blob.touches_border:
        return True
    narrow = blob.thickness / max(blob.taper, 1.0)
    return narrow < gp.resolved_px * scale or blob.taper >= gp.min_taper
