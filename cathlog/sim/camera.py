"""The overhead camera: what the paper's industrial camera sees of a saline-filled phantom.

An orthographic projection onto x-y (the phantom file's convention). The frame is grayscale:
a slightly unevenly lit silicone block, vessel lumens a little brighter than the silicone with
darker walls (refraction at the lumen boundary), and the catheter a dark antialiased curve of
its real width. Blur (optics), a brightness gain and offset (the paper trained its detectors
on brightness-augmented images) and sensor noise vary per frame.

Speed matters (the env renders every step): the static scene is drawn once per phantom; each
frame copies it, draws the catheter, blurs, and adds a window of a precomputed noise tile at a
random offset and flip. The tile is generated once from ``noise_seed`` and the per-frame
offsets, flips and brightness come from the caller's generator, so frames are reproducible.

**The roadmap** (:meth:`Camera.roadmap`) is the image the robot takes once, before the
catheter goes in, with the vessels filled with contrast dye (as a fluoroscopy roadmap): each
pixel is darkened by Beer-Lambert absorption, ``I = I0 exp(-mu T)``, where T (mm) is the length
of the view ray inside the vessels (:meth:`Camera.dye_thickness`: per vessel, the ray's
interval through its tube, a cylinder round each 1 mm piece of centerline; the union of the
vessels' intervals, so a daughter inside its parent adds nothing while one running towards the
camera over its parent adds its own depth). So a branch that leaves towards the camera, whose
projection lies on its parent, shows as a darker stretch of the parent; the detector reads the
junctions from these pixels alone (:mod:`cathlog.vision.roadmap`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import cv2
import numpy as np

from cathlog.errors import ConfigError
from cathlog.sim.catheter import CatheterSim
from cathlog.sim.phantom import CameraSpec, Phantom

_SHIFT = 4  # cv2 sub-pixel drawing: coordinates in 1/16 px
_PAD = 32  # noise tile margin, px: offsets range over 2 * _PAD in each axis


@dataclass(frozen=True)
class CameraConfig:
    """Rendering parameters (gray levels 0-255, sizes in px unless named mm)."""

    width_px: int | None = None  # None: the phantom's camera; otherwise rescale its view
    height_px: int | None = None
    silicone: float = 150.0  # the phantom block
    lumen: float = 178.0  # saline in the vessels: a little brighter
    wall: float = 112.0  # the lumen boundary: dark rim from refraction
    wall_mm: float = 0.35  # rim thickness
    catheter: float = 40.0  # the catheter
    vignetting: float = 0.12  # relative brightness lost at the corners
    blur_sigma_px: float = 0.9  # optical blur (at the default 960x720)
    noise_std: float = 5.0  # sensor noise, gray levels
    brightness_gain: float = 0.10  # per-frame gain drawn uniformly in 1 ± this
    brightness_offset: float = 8.0  # per-frame offset drawn uniformly in ± this, gray levels
    noise_seed: int = 0  # seeds the noise tile (per-frame randomness comes from the env)
    roadmap_background: float = 200.0  # the roadmap's unabsorbed brightness, gray levels
    dye_mu_per_mm: float = 0.04  # the dye's absorption per mm of ray inside a vessel, 1/mm

    def __post_init__(self) -> None:
        if (self.width_px is None) != (self.height_px is None):
            raise ConfigError("camera.width_px and camera.height_px must be given together")
        for name in ("width_px", "height_px"):
            value = getattr(self, name)
            if value is not None and value < 8:
                raise ConfigError(f"camera.{name} must be at least 8 px, got {value}")
        for name in ("noise_std", "blur_sigma_px", "brightness_gain", "brightness_offset"):
            if getattr(self, name) < 0:
                raise ConfigError(f"camera.{name} must be >= 0, got {getattr(self, name)}")
        if not (0 < self.roadmap_background <= 255 and self.dye_mu_per_mm > 0):
            raise ConfigError(
                "camera.roadmap_background must be in (0, 255] and camera.dye_mu_per_mm > 0, "
                f"got {self.roadmap_background} and {self.dye_mu_per_mm}"
            )


@dataclass(frozen=True, eq=False)
class Frame:
    """One camera frame and its ground truth (pixels are (col, row); vectors x right, y up)."""

    image: np.ndarray  # (H, W) uint8
    catheter_mask: np.ndarray  # (H, W) bool, the catheter as drawn
    vessel_mask: np.ndarray  # (H, W) bool, the lumens (the roadmap); shared, do not modify
    tip_px: np.ndarray  # (2,) float
    tip_direction: np.ndarray  # (2,) unit, projected distal direction at the tip
    bend_offset_px: float  # signed D: tip's distance from the proximal shaft line, left > 0
    shaft_dir: np.ndarray  # (2,) unit, projected shaft direction at the bend point
    vessel: str  # the vessel the tip is in
    catheter_px: np.ndarray  # (N, 2) float, the catheter polyline from entry to tip


class Camera:
    """Renders frames of one phantom. Construct once per phantom; ``render`` per step."""

    def __init__(self, phantom: Phantom, config: CameraConfig | None = None):
        self.config = config or CameraConfig()
        c = self.config
        spec = phantom.camera
        if c.width_px is not None:
            spec = spec.scaled(c.width_px, c.height_px)
        self.spec: CameraSpec = spec
        self.phantom = phantom
        self.scale = phantom.camera.width_px / spec.width_px  # >1 for smaller test cameras
        self.background, self.vessel_mask = self._draw_scene()
        self.vessel_mask.setflags(write=False)
        sigma = c.blur_sigma_px / self.scale
        self._sigma = sigma if sigma > 0.3 else 0.0
        self._blurred_background = (
            cv2.GaussianBlur(self.background, (0, 0), self._sigma)
            if self._sigma
            else self.background
        )
        rng = np.random.default_rng(c.noise_seed)
        shape = (spec.height_px + 2 * _PAD, spec.width_px + 2 * _PAD)
        noise = rng.normal(0.0, c.noise_std, shape)
        self._noise_pos = np.clip(noise, 0, 255).astype(np.uint8)
        self._noise_neg = np.clip(-noise, 0, 255).astype(np.uint8)
        self._thickness: np.ndarray | None = None
        self._roadmap: np.ndarray | None = None

    def to_px(self, xyz_mm: np.ndarray) -> np.ndarray:
        return self.spec.to_px(xyz_mm)

    def _draw_scene(self) -> tuple[np.ndarray, np.ndarray]:
        c, spec = self.config, self.spec
        h, w = spec.height_px, spec.width_px
        scene = np.full((h, w), c.silicone, np.float32)
        walls = np.zeros((h, w), np.uint8)
        lumen = np.zeros((h, w), np.uint8)
        wall_px = c.wall_mm / spec.mm_per_px
        for v in self.phantom.vessels.values():
            step = max(1, int(0.5 / 0.25))  # every 0.5 mm of centerline
            px = self.to_px(v.pos[::step])
            r_px = v.rad[::step] / spec.mm_per_px
            for (p, q), r in zip(itertools.pairwise(px), r_px[:-1], strict=True):
                a, b = _fixed(p), _fixed(q)
                cv2.line(walls, a, b, 255, max(1, round(2 * (r + wall_px))), cv2.LINE_AA, _SHIFT)
                cv2.line(lumen, a, b, 255, max(1, round(2 * r)), cv2.LINE_AA, _SHIFT)
        wall_a = walls.astype(np.float32) / 255.0
        lumen_a = lumen.astype(np.float32) / 255.0
        scene = scene * (1 - wall_a) + c.wall * wall_a
        scene = scene * (1 - lumen_a) + c.lumen * lumen_a
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        rr = ((xx - w / 2) / (w / 2)) ** 2 + ((yy - h / 2) / (h / 2)) ** 2
        scene *= 1.0 - c.vignetting * rr / 2.0
        return np.clip(scene, 0, 255).astype(np.uint8), lumen >= 128

    def dye_thickness(self) -> np.ndarray:
        """(H, W) float32 mm: how far each pixel's view ray runs inside the vessels (computed
        once; see the module docstring)."""
        if self._thickness is None:
            h, w = self.spec.height_px, self.spec.width_px
            # computed at half resolution (the roadmap is blurred by the optics anyway) and
            # interpolated: a quarter of the work, and the once-per-phantom cost stays < 1 s
            half = self.spec.scaled(max(8, w // 2), max(8, h // 2)) if w >= 320 else self.spec
            lows, highs = [], []
            for v in self.phantom.vessels.values():
                lo, hi = _vessel_interval(
                    v.pos[::4], v.rad[::4], half, (half.height_px, half.width_px)
                )
                lows.append(lo)
                highs.append(hi)
            thickness = _union_length(np.stack(lows), np.stack(highs))
            if half is not self.spec:
                thickness = cv2.resize(thickness, (w, h), interpolation=cv2.INTER_LINEAR)
            self._thickness = thickness
            self._thickness.setflags(write=False)
        return self._thickness

    def roadmap(self) -> np.ndarray:
        """(H, W) uint8: the contrast roadmap, taken once before the catheter goes in (module
        docstring), with the camera's vignetting, blur and sensor noise (from ``noise_seed``:
        the same image every time)."""
        if self._roadmap is None:
            c, spec = self.config, self.spec
            h, w = spec.height_px, spec.width_px
            yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
            rr = ((xx - w / 2) / (w / 2)) ** 2 + ((yy - h / 2) / (h / 2)) ** 2
            light = c.roadmap_background * (1.0 - c.vignetting * rr / 2.0)
            image = light * np.exp(-c.dye_mu_per_mm * self.dye_thickness())
            if self._sigma:
                image = cv2.GaussianBlur(image, (0, 0), self._sigma)
            rng = np.random.default_rng([c.noise_seed, 1])
            image = image + rng.normal(0.0, c.noise_std, image.shape)
            self._roadmap = np.clip(np.round(image), 0, 255).astype(np.uint8)
            self._roadmap.setflags(write=False)
        return self._roadmap

    def _blur_near(self, sharp: np.ndarray, pts_px: np.ndarray, width: int) -> np.ndarray:
        """Blurred frame: the static scene is blurred once, so only tiles along the catheter
        are blurred per frame (the full-frame blur would cost most of the render)."""
        if self._sigma <= 0:
            return sharp
        out = self._blurred_background.copy()
        h, w = sharp.shape
        margin = int(3 * self._sigma) + 2  # the kernel's reach
        reach = width // 2 + margin + 1
        n = len(pts_px)
        for i in range(0, max(1, n - 1), 6):
            chunk = pts_px[i : i + 7]  # overlapping by one point: the joining segment is covered
            x0 = max(0, int(chunk[:, 0].min()) - reach)
            x1 = min(w, int(chunk[:, 0].max()) + reach + 1)
            y0 = max(0, int(chunk[:, 1].min()) - reach)
            y1 = min(h, int(chunk[:, 1].max()) + reach + 1)
            if x1 <= x0 or y1 <= y0:
                continue
            # blur a window widened by the kernel's reach, keep its inner part
            wx0, wy0 = max(0, x0 - margin), max(0, y0 - margin)
            wx1, wy1 = min(w, x1 + margin), min(h, y1 + margin)
            tile = cv2.GaussianBlur(sharp[wy0:wy1, wx0:wx1], (0, 0), self._sigma)
            out[y0:y1, x0:x1] = tile[y0 - wy0 : y1 - wy0, x0 - wx0 : x1 - wx0]
        return out

    def render(self, sim: CatheterSim, rng: np.random.Generator) -> Frame:
        """Draw the catheter of ``sim`` in its current state; ``rng`` varies noise and light."""
        c, spec = self.config, self.spec
        pose = sim.pose()
        pts_mm = sim.shaft_points()
        pts_px = self.to_px(pts_mm)
        width = max(1, round(sim.config.diameter_mm / spec.mm_per_px))
        poly = [np.round(pts_px * (1 << _SHIFT)).astype(np.int32)]
        sharp = self.background.copy()
        cv2.polylines(sharp, poly, False, int(c.catheter), width, cv2.LINE_AA, _SHIFT)
        mask = np.zeros_like(sharp)
        cv2.polylines(mask, poly, False, 1, width, cv2.LINE_8, _SHIFT)
        img = self._blur_near(sharp, pts_px, width)
        # the same draws whatever the config, so a noise level never changes what follows
        oy, ox = rng.integers(0, 2 * _PAD, size=2)
        flip, u_gain, u_offset = rng.random(3)
        if c.noise_std > 0:
            h, w = img.shape
            pos = self._noise_pos[oy : oy + h, ox : ox + w]
            neg = self._noise_neg[oy : oy + h, ox : ox + w]
            if flip < 0.5:
                pos, neg = neg, pos  # a sign flip doubles the patterns for free
            img = cv2.subtract(cv2.add(img, pos), neg)
        gain = 1.0 + c.brightness_gain * (2 * u_gain - 1)
        offset = c.brightness_offset * (2 * u_offset - 1)
        lut = np.clip(np.arange(256, dtype=np.float32) * gain + offset, 0, 255).astype(np.uint8)
        img = cv2.LUT(img, lut)
        tip_px = self.to_px(pose.tip)
        direction, shaft, offset_mm = pose.in_image()
        offset_px = offset_mm / spec.mm_per_px
        return Frame(
            image=img,
            catheter_mask=mask.view(bool),  # 0/1 bytes: the same array as bool, no copy
            vessel_mask=self.vessel_mask,
            tip_px=tip_px,
            tip_direction=direction,
            bend_offset_px=offset_px,
            shaft_dir=shaft,
            vessel=pose.vessel,
            catheter_px=pts_px,
        )


def _vessel_interval(
    pos: np.ndarray, rad: np.ndarray, spec: CameraSpec, shape: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """(lowest, highest) z (mm) where each pixel's view ray (along z) is inside one vessel's
    tube (NaN where it misses), the tube being a cylinder of the local radius round each piece
    of the centerline ``pos`` (N, 3) mm with radii ``rad`` (N,) mm."""
    h, w = shape
    lo = np.full(shape, np.inf, np.float32)
    hi = np.full(shape, -np.inf, np.float32)
    px = spec.to_px(pos)
    for k in range(len(pos) - 1):
        p0, p1, r = pos[k], pos[k + 1], float(max(rad[k], rad[k + 1]))
        axis = p1 - p0
        length = float(np.linalg.norm(axis))
        if length < 1e-9:
            continue
        a = axis / length
        reach = r / spec.mm_per_px + 2
        c0 = max(0, int(min(px[k, 0], px[k + 1, 0]) - reach))
        c1 = min(w, int(max(px[k, 0], px[k + 1, 0]) + reach) + 1)
        r0 = max(0, int(min(px[k, 1], px[k + 1, 1]) - reach))
        r1 = min(h, int(max(px[k, 1], px[k + 1, 1]) + reach) + 1)
        if c1 <= c0 or r1 <= r0:
            continue
        cols, rows = np.meshgrid(np.arange(c0, c1) + 0.5, np.arange(r0, r1) + 0.5)
        xy = spec.to_mm(np.stack([cols, rows], axis=-1))
        # the ray q(z) = (x, y, z); with c = q(0) - p0: |q - axis point|^2 = A z^2 + B z + C
        cx, cy, cz = xy[..., 0] - p0[0], xy[..., 1] - p0[1], -p0[2]
        ca = cx * a[0] + cy * a[1] + cz * a[2]
        qa = 1.0 - a[2] ** 2
        qb = 2.0 * (cz - a[2] * ca)
        qc = cx * cx + cy * cy + cz * cz - ca * ca - r * r
        if qa < 1e-6:  # a piece pointing at the camera: the ray runs along it
            inside = qc <= 0
            z_lo = np.where(inside, -ca / a[2], np.nan) if a[2] else np.full_like(qc, np.nan)
            z_lo, z_hi = (
                np.minimum(z_lo, z_lo + length / a[2]),
                np.maximum(z_lo, z_lo + length / a[2]),
            )
        else:
            disc = qb * qb - 4 * qa * qc
            root = np.sqrt(np.maximum(disc, 0.0))
            z_lo = np.where(disc > 0, (-qb - root) / (2 * qa), np.nan)
            z_hi = np.where(disc > 0, (-qb + root) / (2 * qa), np.nan)
            if abs(a[2]) > 1e-9:  # keep the part whose foot on the axis lies in this piece
                t_lo, t_hi = -ca / a[2], (length - ca) / a[2]
                z_lo = np.maximum(z_lo, np.minimum(t_lo, t_hi) - 0.25)
                z_hi = np.minimum(z_hi, np.maximum(t_lo, t_hi) + 0.25)
            else:
                off = (ca < -0.25) | (ca > length + 0.25)
                z_lo = np.where(off, np.nan, z_lo)
        hit = z_hi > z_lo
        sub_lo, sub_hi = lo[r0:r1, c0:c1], hi[r0:r1, c0:c1]
        sub_lo[hit] = np.minimum(sub_lo[hit], z_lo[hit])
        sub_hi[hit] = np.maximum(sub_hi[hit], z_hi[hit])
    for k in (0, len(pos) - 1):  # round ends: a cut tube would leave wedges at junctions
        _sphere_interval(lo, hi, pos[k], float(rad[k]), px[k], spec)
    missed = ~(hi > lo)
    lo[missed], hi[missed] = np.nan, np.nan
    return lo, hi


def _sphere_interval(lo, hi, centre, r, centre_px, spec: CameraSpec) -> None:
    """Widen the (lo, hi) z bounds (in place) by a sphere of radius ``r`` mm at ``centre``."""
    h, w = lo.shape
    reach = r / spec.mm_per_px + 2
    c0, c1 = max(0, int(centre_px[0] - reach)), min(w, int(centre_px[0] + reach) + 1)
    r0, r1 = max(0, int(centre_px[1] - reach)), min(h, int(centre_px[1] + reach) + 1)
    if c1 <= c0 or r1 <= r0:
        return
    cols, rows = np.meshgrid(np.arange(c0, c1) + 0.5, np.arange(r0, r1) + 0.5)
    xy = spec.to_mm(np.stack([cols, rows], axis=-1))
    d2 = (xy[..., 0] - centre[0]) ** 2 + (xy[..., 1] - centre[1]) ** 2
    hit = d2 < r * r
    half = np.sqrt(np.maximum(0.0, r * r - d2))
    sub_lo, sub_hi = lo[r0:r1, c0:c1], hi[r0:r1, c0:c1]
    sub_lo[hit] = np.minimum(sub_lo[hit], (centre[2] - half)[hit])
    sub_hi[hit] = np.maximum(sub_hi[hit], (centre[2] + half)[hit])


def _union_length(lows: np.ndarray, highs: np.ndarray) -> np.ndarray:
    """(H, W) float32: the total length of the union of V intervals per pixel ((V, H, W) bounds,
    NaN where absent)."""
    order = np.argsort(np.where(np.isnan(lows), np.inf, lows), axis=0)
    lows = np.take_along_axis(lows, order, axis=0)
    highs = np.take_along_axis(highs, order, axis=0)
    total = np.zeros(lows.shape[1:], np.float32)
    reach = np.full(lows.shape[1:], -np.inf, np.float32)
    for lo, hi in zip(lows, highs, strict=True):
        valid = ~np.isnan(lo)
        start = np.maximum(lo, reach)
        gain = np.where(valid, np.maximum(0.0, hi - start), 0.0)
        total += gain.astype(np.float32)
        reach = np.where(valid, np.maximum(reach, hi), reach)
    return total


def _fixed(p: np.ndarray) -> tuple[int, int]:
    return round(float(p[0]) * (1 << _SHIFT)), round(float(p[1]) * (1 << _SHIFT))
