"""Simulated overhead IR cameras: what a camera behind an IR-pass filter sees of the robots' LEDs.

Image formation, per frame (`IrCameraModel.render`), in digital numbers (DN) of an 8-bit image
at unit gain (a 16-bit camera delivers the same scaled by 257):

* each robot's LEDs (the rig's pattern, at its LED height) at the robot's TRUE pose, projected
  through the TRUE camera (pinhole + the calibration's OpenCV distortion, `cv2.projectPoints`);
* each LED is a Gaussian PSF (optics `psf_sigma_px` combined with the LED's own disc) integrated
  exactly over every pixel (differences of the error function at the pixel edges, separable),
  computed only in a window of +-4 sigma around the LED; its total flux falls with distance
  squared, the LED's emission cone (cos^emission_exp) and the lens' relative illumination
  (cos^vignetting_exp of the field angle);
* LEDs whose line of sight passes through an obstacle or the object (prisms up to their
  `height_m`, `drivers.sim.led_occlusion`) are not drawn;
* the rig's floor beacons (always-lit IR markers on the floor, drawn like LEDs, hidden like them);
* static stray reflections (seeded spots on the floor and obstacle tops: some LED-sized, some
  larger blobs, some streaks; each camera sees a seeded subset: drivers/sim/stray_reflections.py),
  a dim ambient background with the lens' falloff, the black level;
* noise: shot noise on the LEDs (Gaussian approximation of Poisson, per window) and the
  background's shot + read noise from a precomputed bank of normal deviates read at a random
  offset each frame (generating 1.3 M fresh deviates would cost more than the whole render);
* gain, then rounding and saturation at the full scale.

`SimCameraFactory` ties models to a running simulated world: `open(camera_id, clock)` gives a
camera source whose `read` waits for the camera's next frame tick (fps on the clock), renders
the ground truth of that moment, and adds dropped frames, late frames and timestamp jitter, all
seeded. Frames are rendered only when read (`on_demand`), so an idle run costs nothing.

The simulated TRUE camera differs from the rig's calibration file by a seeded perturbation
(`CalibrationErrorModel`: by default 1 mm of position and 0.05 deg of rotation per axis,
0.05 % of focal length, 0.3 px of principal point, standard deviations), so a localizer using
the file sees a realistic calibration error. Pass `calibration_error=None` for exact cameras.
A camera may be bumped mid-run (`SimCameraFactory.bumps`, drivers/sim/camera_bump.py).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from scipy.special import erf

from calibration.camera_file import CameraCalibration
from calibration.markers import marker_array
from calibration.projection import backproject_to_plane, camera_centre_m, undistort_pixels
from calibration.rig import Rig
from drivers.camera.frame import Frame
from drivers.camera.source import CameraError, CameraTimeout
from drivers.sim.camera_bump import CameraBump, bumped_calibration
from drivers.sim.led_occlusion import Prism, occluded
from drivers.sim.stray_reflections import StrayReflection, seeded_strays
from plans.geometry import to_world
from plans.scene import Scene

#: Distance (m) at which an LED straight below the camera gives `led_flux_dn`.
REFERENCE_DISTANCE_M = 2.75
#: PSF windows reach this many sigmas from the LED (the cut-off flux is < 1e-4 of the LED's).
WINDOW_SIGMAS = 4.0
#: Extra rows/columns of the noise bank: each frame reads it at a random offset in this range.
NOISE_BANK_PAD = 127
_NOISE_BANK_SEED = 20240917
#: Pixel step of the grid on which the lens' relative illumination is computed (then resized).
_FALLOFF_STEP_PX = 32
#: How often (s of wall time) a camera waiting for its next frame tick reads a clock that is
#: not time.monotonic.
CLOCK_LOOK_S = 0.002


@dataclass(frozen=True)
class IrCameraParams:
    """Sensor, optics and timing of a simulated IR camera. Brightness values are DN of an 8-bit
    image at gain 1 (scaled by 257 for bit_depth 16)."""

    fps: float = 15.0  # frames per second (a rig camera's settings.fps overrides it)
    bit_depth: int = 8  # 8 or 16
    gain: float = 1.0  # amplifier gain: scales signal, shot noise and read noise
    led_flux_dn: float = 2000.0  # total DN of one LED image at REFERENCE_DISTANCE_M, on axis
    led_diameter_m: float = 0.005  # the LED's emitting disc
    emission_exp: float = 1.0  # LED intensity ~ cos(angle from its axis, which points up)^exp
    vignetting_exp: float = 2.0  # relative illumination ~ cos(field angle)^exp
    psf_sigma_px: float = 0.9  # optics blur (Gaussian sigma, px)
    electrons_per_dn: float = 4.0  # shot noise: a signal of S DN has variance S * gain / this
    read_noise_dn: float = 1.2  # sigma (DN)
    black_level_dn: float = 5.0
    background_dn: float = 6.0  # ambient IR through the filter, on axis
    stray_reflections: int = 8  # seeded static spots (0: none)
    stray_visible_prob: float = 0.6  # chance that a camera sees a given reflection
    drop_prob: float = 0.01  # a frame tick that delivers nothing
    late_prob: float = 0.02  # a frame delivered (and stamped) `late_s` after its exposure
    late_s: float = 0.04
    jitter_s: float = 0.002  # sigma of the timestamp noise
    sync_skew_s: float = 0.003  # cameras share a trigger; each is offset by up to this
    seed: int = 0

    def __post_init__(self):
        if self.bit_depth not in (8, 16):
            raise ValueError(f"bit_depth {self.bit_depth}: expected 8 or 16")
        if not (self.fps > 0 and math.isfinite(self.fps)):
            raise ValueError(f"fps {self.fps}: expected a positive frame rate")
        for name in ("drop_prob", "late_prob", "stray_visible_prob"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} {getattr(self, name)}: expected a probability")
        if self.psf_sigma_px <= 0 or self.gain <= 0 or self.electrons_per_dn <= 0:
            raise ValueError("psf_sigma_px, gain and electrons_per_dn must be > 0")

    @property
    def full_scale(self) -> int:
        return 255 if self.bit_depth == 8 else 65535

    @property
    def scale(self) -> float:
        """DN of the output image per 8-bit DN."""
        return 1.0 if self.bit_depth == 8 else 257.0


@dataclass(frozen=True)
class CalibrationErrorModel:
    """Standard deviations of the seeded difference between the simulated true camera and its
    calibration file: position (m, per axis), rotation (rad, per axis), focal length (relative),
    principal point (px).

    As in the lab, the floor pose of a file was fitted (`micad calibrate floor`) to what the
    true camera sees of the floor: the true pose is the one under which the true intrinsics see
    the floor where the file says, plus the fit's own error (`position_m`, `rotation_rad`). The
    defaults are what our calibration routine leaves on simulated views
    (benchmarks/calibration_accuracy.py: focal length 0.013 %, principal point 0.3 px, floor
    points within 0.17 mm rms, the LED plane within 0.18 mm), taken 1.5 to 2 times as large; the
    shipped rig files declare the resulting error on the LED plane (`floor.rms_m`)."""

    position_m: float = 0.0002
    rotation_rad: float = math.radians(0.004)
    focal_rel: float = 0.0003
    principal_px: float = 0.5


DEFAULT_CALIBRATION_ERROR = CalibrationErrorModel()


def perturbed_calibration(
    cal: CameraCalibration, model: CalibrationErrorModel | None, rng: np.random.Generator
) -> CameraCalibration:
    """The true camera of a simulation whose calibration file is `cal` (exact for None)."""
    if model is None:
        return cal
    k = np.array(cal.camera_matrix, dtype=float)
    scale = 1.0 + rng.normal(0.0, model.focal_rel)
    k[0, 0] *= scale
    k[1, 1] *= scale
    k[0, 1] *= scale
    k[:2, 2] += rng.normal(0.0, model.principal_px, 2)
    # the pose the floor calibration would have found for these intrinsics: the floor points
    # the file sees across the image, seen at the same pixels by the true camera
    w, h = cal.image_size
    u, v = np.meshgrid(np.linspace(0.05, 0.95, 9) * w, np.linspace(0.05, 0.95, 7) * h)
    px = np.column_stack([u.ravel(), v.ravel()])
    floor = backproject_to_plane(cal, px, 0.0)
    floor3 = np.column_stack([floor, np.zeros(len(floor))])
    ok, rvec_fit, tvec_fit = cv2.solvePnP(
        floor3,
        px,
        k,
        np.asarray(cal.dist_coeffs, dtype=float),
        np.asarray(cal.rvec, dtype=float).reshape(3, 1).copy(),
        np.asarray(cal.tvec, dtype=float).reshape(3, 1).copy(),
        useExtrinsicGuess=True,
        flags=cv2.SOLVEPNP_ITERATIVE,
    )
    rot = cv2.Rodrigues(rvec_fit)[0] if ok else cal.rotation
    tvec = tvec_fit.reshape(3) if ok else np.asarray(cal.tvec, dtype=float)
    centre = -rot.T @ tvec + rng.normal(0.0, model.position_m, 3)
    turn = cv2.Rodrigues(rng.normal(0.0, model.rotation_rad, 3).reshape(3, 1))[0]
    r_true = turn @ rot
    rvec = cv2.Rodrigues(r_true)[0].reshape(3)
    return dataclasses.replace(
        cal,
        camera_matrix=k,
        rvec=rvec,
        tvec=-r_true @ centre,
        source=f"{cal.source} (simulated true camera)",
    )


_BANKS: dict[tuple[int, int], np.ndarray] = {}
_BANKS_LOCK = threading.Lock()


def noise_bank(height_px: int, width_px: int) -> np.ndarray:
    """A (height + pad, width + pad) float32 bank of standard normal deviates (made once)."""
    key = (height_px, width_px)
    with _BANKS_LOCK:
        bank = _BANKS.get(key)
        if bank is None:
            rng = np.random.default_rng(_NOISE_BANK_SEED)
            shape = (height_px + NOISE_BANK_PAD, width_px + NOISE_BANK_PAD)
            bank = rng.standard_normal(shape, dtype=np.float32)
            _BANKS[key] = bank
        return bank


def pixel_weights(centre_px: float, sigma_px: float, lo: int, hi: int) -> np.ndarray:
    """Fraction of a 1-D Gaussian (centre, sigma) falling on each pixel lo..hi-1 (pixel i spans
    i - 0.5 .. i + 0.5)."""
    edges = np.arange(lo, hi + 1, dtype=float) - 0.5
    cdf = erf((edges - centre_px) / (math.sqrt(2.0) * sigma_px))
    return 0.5 * np.diff(cdf)


def add_spot(
    image: np.ndarray,
    u_px: float,
    v_px: float,
    flux: float,
    sigma_px: float,
    noise: tuple[np.random.Generator, float] | None = None,
) -> bool:
    """Add a pixel-integrated Gaussian spot of total `flux` at (u, v) (column, row) to the
    float image; with `noise` = (rng, variance per unit signal) adds its shot noise. False when
    the spot's window lies outside the image."""
    h, w = image.shape
    half = int(math.ceil(WINDOW_SIGMAS * sigma_px))
    cu, cv = int(math.floor(u_px + 0.5)), int(math.floor(v_px + 0.5))
    x0, x1 = max(0, cu - half), min(w, cu + half + 1)
    y0, y1 = max(0, cv - half), min(h, cv + half + 1)
    if x0 >= x1 or y0 >= y1:
        return False
    window = flux * np.outer(
        pixel_weights(v_px, sigma_px, y0, y1), pixel_weights(u_px, sigma_px, x0, x1)
    )
    if noise is not None:
        rng, per_dn = noise
        window += np.sqrt(window * per_dn) * rng.standard_normal(window.shape)
    image[y0:y1, x0:x1] += window
    return True


class IrCameraModel:
    """One simulated camera: its true calibration, the scene's prisms and the static part of its
    image (background, strays, noise levels), prepared once; `render` makes a frame."""

    def __init__(
        self,
        cal_true: CameraCalibration,
        rig: Rig,
        scene: Scene | None,
        params: IrCameraParams,
        strays: Sequence[StrayReflection] = (),
        stray_rng: np.random.Generator | None = None,
    ):
        self.rig = rig
        self.scene = scene
        self.params = params
        self.width_px, self.height_px = (int(v) for v in cal_true.image_size)
        self._set_pose(cal_true)
        self.beacons_m = marker_array(rig.beacons)  # always lit, on the floor
        self.obstacles = (
            [Prism(o.array(), h) for o, h in zip(scene.obstacles, scene.obstacle_heights_m())]
            if scene is not None
            else []
        )
        self._patterns = {p.robot_id: p for p in rig.patterns}
        self._bank = noise_bank(self.height_px, self.width_px)
        self._per_dn = params.gain / params.electrons_per_dn  # shot variance per DN of signal
        self._build_static(strays, stray_rng)

    def _set_pose(self, cal_true: CameraCalibration) -> None:
        self.cal = cal_true
        self.rotation = cal_true.rotation
        self.centre_m = camera_centre_m(cal_true)
        self._rvec = np.asarray(cal_true.rvec, dtype=float).reshape(3, 1)
        self._tvec = np.asarray(cal_true.tvec, dtype=float).reshape(3, 1)
        self._k = np.asarray(cal_true.camera_matrix, dtype=float)
        self._dist = np.asarray(cal_true.dist_coeffs, dtype=float)

    def moved(self, cal_true: CameraCalibration) -> IrCameraModel:
        """This camera turned or shifted to `cal_true` (drivers/sim/camera_bump.py): the same
        sensor and reflections, seen from there."""
        out = copy.copy(self)
        out._set_pose(cal_true)
        out._build_static([s for s, _ in self._stray_gains], None, self._stray_gains)
        return out

    # ------------------------------------------------------------------ static part
    def falloff(self) -> np.ndarray:
        """(h, w) relative illumination cos(field angle)^vignetting_exp of every pixel."""
        step = _FALLOFF_STEP_PX
        us = np.arange(0, self.width_px + step, step, dtype=float)
        vs = np.arange(0, self.height_px + step, step, dtype=float)
        gu, gv = np.meshgrid(us, vs)
        xy = undistort_pixels(self.cal, np.column_stack([gu.ravel(), gv.ravel()]))
        cos = 1.0 / np.sqrt(1.0 + np.sum(xy * xy, axis=1))
        coarse = (cos**self.params.vignetting_exp).reshape(gv.shape).astype(np.float32)
        full = cv2.resize(
            coarse,
            (coarse.shape[1] * step, coarse.shape[0] * step),
            interpolation=cv2.INTER_LINEAR,
        )
        return np.ascontiguousarray(full[: self.height_px, : self.width_px])

    def _build_static(self, strays, stray_rng, gains=None) -> None:
        p = self.params
        light = p.gain * p.background_dn * self.falloff()
        self.strays_seen: list[StrayReflection] = []
        self._stray_gains: list[tuple[StrayReflection, float]] = []
        for k, s in enumerate(strays):
            if stray_rng is not None and stray_rng.random() > p.stray_visible_prob:
                continue
            brightness = stray_rng.uniform(0.5, 1.5) if stray_rng is not None else 1.0
            brightness = gains[k][1] if gains is not None else brightness
            self._stray_gains.append((s, brightness))
            if self._add_stray(light, s, p.gain * brightness):
                self.strays_seen.append(s)
        # sigma of the background noise: its shot noise plus read noise (DN)
        self._sigma = np.sqrt(light * self._per_dn + (p.gain * p.read_noise_dn) ** 2).astype(
            np.float32
        )
        self._static = (light + p.black_level_dn).astype(np.float32)

    def _add_stray(self, image: np.ndarray, s: StrayReflection, gain: float) -> bool:
        uv, depth = self.project(np.asarray([s.xyz_m], dtype=float))
        if depth[0] <= 0:
            return False
        u, v = uv[0]
        if s.length_px <= 0:
            return add_spot(image, u, v, s.flux_dn * gain, s.sigma_px)
        n = max(2, int(math.ceil(s.length_px / max(s.sigma_px, 0.5))))
        hit = False
        for t in np.linspace(-0.5, 0.5, n):
            du, dv = (
                t * s.length_px * math.cos(s.angle_rad),
                t * s.length_px * math.sin(s.angle_rad),
            )
            hit |= add_spot(image, u + du, v + dv, s.flux_dn * gain / n, s.sigma_px)
        return hit

    # -------------------------------------------------------------------- geometry
    def project(self, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3) world points -> ((n, 2) distorted pixels, (n,) depth along the optical axis)."""
        pts = np.asarray(points_m, dtype=float).reshape(-1, 3)
        px, _ = cv2.projectPoints(pts, self._rvec, self._tvec, self._k, self._dist)
        depth = pts @ self.rotation[2] + self._tvec[2, 0]
        return px.reshape(-1, 2), depth

    def led_points(self, poses: Mapping[str, Sequence[float]]) -> tuple[list[str], np.ndarray]:
        """Robot ids (one per LED) and (n, 3) world LED positions for robot poses (x, y, th)."""
        ids, pts = [], []
        for rid, pose in poses.items():
            pattern = self._patterns.get(rid)
            if pattern is None:
                continue  # a robot without LEDs in this rig
            xy = to_world((float(pose[0]), float(pose[1]), float(pose[2])), pattern.leds_m)
            pts.append(np.column_stack([xy, np.full(len(xy), pattern.height_m)]))
            ids += [rid] * len(xy)
        if not pts:
            return [], np.zeros((0, 3))
        return ids, np.vstack(pts)

    def visible_leds(
        self,
        poses: Mapping[str, Sequence[float]],
        object_pose: Sequence[float] | None = None,
    ) -> dict[str, Any]:
        """Where each LED lands: {"robot": ids, "world_m": (n, 3), "pixel": (n, 2), "hidden":
        (n,) occluded, "in_image": (n,) centre inside the image}."""
        ids, pts = self.led_points(poses)
        prisms = list(self.obstacles)
        if object_pose is not None and self.scene is not None:
            obj = to_world(tuple(object_pose), self.scene.object.array())
            prisms.append(Prism(obj, self.scene.object_height_m))
        hidden = occluded(pts, self.centre_m, prisms)
        px, depth = self.project(pts) if len(pts) else (np.zeros((0, 2)), np.zeros(0))
        w, h = self.width_px, self.height_px
        inside = (
            (depth > 0)
            & (px[:, 0] >= -0.5)
            & (px[:, 0] <= w - 0.5)
            & (px[:, 1] >= -0.5)
            & (px[:, 1] <= h - 0.5)
        )
        return {"robot": ids, "world_m": pts, "pixel": px, "hidden": hidden, "in_image": inside}

    def visible_beacons(self, object_pose: Sequence[float] | None = None) -> dict[str, Any]:
        """Where the rig's floor beacons land: {"world_m", "pixel", "hidden"} as for LEDs."""
        pts = self.beacons_m
        prisms = list(self.obstacles)
        if object_pose is not None and self.scene is not None:
            obj = to_world(tuple(object_pose), self.scene.object.array())
            prisms.append(Prism(obj, self.scene.object_height_m))
        hidden = occluded(pts, self.centre_m, prisms) if len(pts) else np.zeros(0, dtype=bool)
        px = self.project(pts)[0] if len(pts) else np.zeros((0, 2))
        return {"world_m": pts, "pixel": px, "hidden": hidden}

    # ----------------------------------------------------------------------- render
    def render(
        self,
        poses: Mapping[str, Sequence[float]],
        rng: np.random.Generator,
        object_pose: Sequence[float] | None = None,
    ) -> np.ndarray:
        """One frame: a (h, w) uint8 or uint16 image of the LEDs at `poses` {robot id: (x_m,
        y_m, heading_rad)} (true poses), the object at `object_pose` hiding what it covers."""
        p = self.params
        h, w = self.height_px, self.width_px
        dy, dx = (int(v) for v in rng.integers(0, NOISE_BANK_PAD + 1, 2))
        image = self._sigma * self._bank[dy : dy + h, dx : dx + w]
        image += self._static
        leds = self.visible_leds(poses, object_pose)
        beacons = self.visible_beacons(object_pose)
        pts = np.vstack([leds["world_m"], beacons["world_m"]])
        px = np.vstack([leds["pixel"], beacons["pixel"]])
        hidden = np.concatenate([leds["hidden"], beacons["hidden"]])
        f = float(self._k[0, 0])
        for i in np.flatnonzero(~hidden):
            d_vec = self.centre_m - pts[i]
            dist = float(np.linalg.norm(d_vec))
            depth = float((pts[i] - self.centre_m) @ self.rotation[2])
            if depth <= 0:
                continue
            cos_emit = max(0.0, d_vec[2] / dist)
            cos_field = depth / dist
            flux = (
                p.gain
                * p.led_flux_dn
                * (REFERENCE_DISTANCE_M / dist) ** 2
                * cos_emit**p.emission_exp
                * cos_field**p.vignetting_exp
            )
            disc_px = f * p.led_diameter_m / depth
            sigma = math.sqrt(p.psf_sigma_px**2 + disc_px * disc_px / 16.0)  # disc variance r^2/4
            add_spot(image, float(px[i, 0]), float(px[i, 1]), flux, sigma, (rng, self._per_dn))
        if p.bit_depth == 8:
            np.clip(image, 0.0, 255.0, out=image)
            return cv2.convertScaleAbs(image)  # rounds to nearest; the clip made it >= 0
        image *= p.scale
        np.clip(image, 0.0, 65535.0, out=image)
        return np.rint(image).astype(np.uint16)


_MODELS: dict[tuple, tuple[Any, ...]] = {}


def render_ir_image(
    cal_true: CameraCalibration,
    rig: Rig,
    poses: Mapping[str, Sequence[float]],
    scene: Scene | None,
    params: IrCameraParams,
    rng: np.random.Generator,
    object_pose: Sequence[float] | None = None,
) -> np.ndarray:
    """One IR image of camera `cal_true` (the simulation's true camera) seeing the robots at
    their true `poses` {robot id: (x_m, y_m, heading_rad)}. Strays are seeded by `params.seed`
    (static); noise comes from `rng`. The prepared camera model is cached between calls."""
    key = (id(cal_true), id(rig), id(scene), params)
    entry = _MODELS.get(key)
    if entry is None:
        stray_rng = np.random.default_rng([params.seed, 1])
        strays = seeded_strays(scene, params, stray_rng)
        model = IrCameraModel(cal_true, rig, scene, params, strays, stray_rng)
        if len(_MODELS) >= 16:
            _MODELS.clear()
        entry = _MODELS[key] = (cal_true, rig, scene, model)  # refs keep the ids valid
    return entry[3].render(poses, rng, object_pose)


# --------------------------------------------------------------------------- sources


def _camera_index(rig: Rig, camera_id: str) -> int:
    for i, c in enumerate(rig.cameras):
        if c.id == camera_id:
            return i
    raise CameraError(
        f"camera {camera_id}: not in the rig {rig.source} (it has {[c.id for c in rig.cameras]})"
    )


class SimCameraSource:
    """A simulated camera as a camera source (see the module doc); made by `SimCameraFactory`."""

    on_demand = True

    def __init__(
        self,
        factory: SimCameraFactory,
        camera_id: str,
        model: IrCameraModel,
        clock: Callable[[], float],
        fps: float,
        rng: np.random.Generator,
        phase_s: float,
    ):
        self.camera_id = camera_id
        self.model = model
        self.period_s = 1.0 / fps
        self.phase_s = phase_s
        self._factory = factory
        self._clock = clock
        self._rng = rng
        self._last_tick: int | None = None
        self._count = 0
        self._closed = threading.Event()
        self.last_truth = None  # the ground truth of the last frame (for tests and benchmarks)
        self.dropped = 0
        self.late = 0

    def _wait_until(self, t_s: float, deadline: float) -> bool:
        """Wait until the clock reads `t_s`; False when the wall-clock `deadline` comes first."""
        while True:
            now = self._clock()
            if now >= t_s:
                return True
            left = deadline - time.monotonic()
            if left <= 0 or self._closed.is_set():
                return False
            # On wall time wait exactly; another clock (a simulation's) may run at any rate, so
            # look at it again every CLOCK_LOOK_S.
            step = t_s - now if self._clock is time.monotonic else min(t_s - now, CLOCK_LOOK_S)
            self._closed.wait(min(left, step))

    def read(self, timeout_s: float) -> Frame:
        deadline = time.monotonic() + timeout_s
        p = self.model.params
        while True:
            if self._closed.is_set():
                raise CameraError(f"camera {self.camera_id} (sim): closed")
            k = math.ceil((self._clock() - self.phase_s) / self.period_s)
            if self._last_tick is not None:
                k = max(k, self._last_tick + 1)
            tick = self.phase_s + k * self.period_s
            if not self._wait_until(tick, deadline):
                if self._closed.is_set():
                    raise CameraError(f"camera {self.camera_id} (sim): closed")
                raise CameraTimeout(
                    f"camera {self.camera_id} (sim): no frame within {timeout_s:g} s"
                )
            self._last_tick = k
            if self._rng.random() < p.drop_prob:
                self.dropped += 1
                continue
            truth = self._factory.truth()
            poses = self._factory.poses(truth)
            self.model = self._factory.model_at(self.camera_id, truth)
            image = self.model.render(poses, self._rng, truth.object_pose if truth else None)
            stamp = tick + float(self._rng.normal(0.0, p.jitter_s)) if p.jitter_s > 0 else tick
            if self._rng.random() < p.late_prob:
                stamp += p.late_s
                self.late += 1
            if not self._wait_until(stamp, deadline + p.late_s):
                raise CameraTimeout(
                    f"camera {self.camera_id} (sim): no frame within {timeout_s:g} s"
                )
            self.last_truth = truth
            frame = Frame(self.camera_id, stamp, image, self._count)
            self._count += 1
            return frame

    def close(self) -> None:
        self._closed.set()


def true_camera(
    cal: CameraCalibration, model: CalibrationErrorModel | None, seed: int, index: int
) -> tuple[CameraCalibration, np.random.Generator]:
    """Camera `index` of a rig simulated with `seed`: its true calibration (`cal` perturbed by
    `model`) and the generator that goes on to draw its noise and timing."""
    rng = np.random.default_rng([seed, 2, index])
    return perturbed_calibration(cal, model, rng), rng


@dataclass
class SimCameraFactory:
    """The cameras of `rig` over a simulated world.

    `fleet`: anything with `ground_truth()` (a running `drivers.sim.fleet.SimulatedFleet`);
    `robot_ids`: the rig robot id of each fleet robot, in fleet order (default: the rig's
    robots in file order); `scene`: default the fleet's; `seed` (default `params.seed`) draws the
    calibration error, the strays and every camera's noise and timing; `calibration_error`:
    None for cameras exactly as their files say; `strays`: replaces the seeded reflections.
    """

    fleet: Any
    rig: Rig
    scene: Scene | None = None
    params: IrCameraParams = field(default_factory=IrCameraParams)
    seed: int | None = None
    robot_ids: Sequence[str] | None = None
    calibration_error: CalibrationErrorModel | None = DEFAULT_CALIBRATION_ERROR
    strays: Sequence[StrayReflection] | None = None
    #: cameras knocked out of place mid-run (drivers/sim/camera_bump.py)
    bumps: Sequence[CameraBump] = ()

    def __post_init__(self):
        if self.scene is None:
            self.scene = getattr(self.fleet, "scene", None)
        seed = self.params.seed if self.seed is None else self.seed
        self.seed = seed
        if self.robot_ids is None:
            self.robot_ids = tuple(p.robot_id for p in self.rig.patterns)
        self.robot_ids = tuple(self.robot_ids)
        stray_rng = np.random.default_rng([seed, 1])
        explicit = self.strays is not None
        stray_list = (
            list(self.strays) if explicit else seeded_strays(self.scene, self.params, stray_rng)
        )
        self.models: dict[str, IrCameraModel] = {}
        self._phases: dict[str, float] = {}
        for i, cam in enumerate(self.rig.cameras):
            true, rng = true_camera(cam.calibration, self.calibration_error, seed, i)
            params = self.params
            if "fps" in cam.settings:
                params = dataclasses.replace(params, fps=float(cam.settings["fps"]))
            self.models[cam.id] = IrCameraModel(
                true, self.rig, self.scene, params, stray_list, None if explicit else rng
            )
            self._phases[cam.id] = float(rng.uniform(0.0, params.sync_skew_s))
        self._opened = 0
        for b in self.bumps:
            _camera_index(self.rig, b.camera_id)
        self._bumped: dict[str, IrCameraModel] = {}

    def model_at(self, camera_id: str, truth) -> IrCameraModel:
        """Camera `camera_id` as it is at `truth`'s simulated time (bumped from its bump's time)."""
        done = self._bumped.get(camera_id)
        if done is not None:
            return done
        model = self.models[camera_id]
        now = getattr(truth, "sim_time_s", None)
        for b in self.bumps:
            if b.camera_id == camera_id and now is not None and now >= b.at_s:
                moved = bumped_calibration(model.cal, b.roll_rad, b.tilt_rad)
                model = self._bumped[camera_id] = model.moved(moved)
        return model

    def true_calibration(self, camera_id: str) -> CameraCalibration:
        """The simulation's true camera (for tests and benchmarks; the localizer never sees it)."""
        _camera_index(self.rig, camera_id)
        return self._bumped.get(camera_id, self.models[camera_id]).cal

    def truth(self):
        return self.fleet.ground_truth()

    def poses(self, truth) -> dict[str, tuple[float, float, float]]:
        if truth is None:
            return {}
        return {rid: tuple(pose) for rid, pose in zip(self.robot_ids, truth.robot_poses)}

    def open(self, camera_id: str, clock: Callable[[], float] = time.monotonic) -> SimCameraSource:
        i = _camera_index(self.rig, camera_id)
        model = self.models[camera_id]
        self._opened += 1
        rng = np.random.default_rng([self.seed, 3, i, self._opened])
        return SimCameraSource(
            self, camera_id, model, clock, model.params.fps, rng, self._phases[camera_id]
        )
