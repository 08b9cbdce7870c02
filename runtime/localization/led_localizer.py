"""The IR-LED localizer: camera frames -> robot fixes with honest error bounds.

Per frame set (one frame per camera, taken at about the same time):

1. blobs in each image (`runtime.localization.blobs`: sub-pixel centroids, shape checks);
2. each camera's floor beacons found among its blobs and its pose checked against them
   (`runtime.localization.beacons`); beacon blobs are never LEDs, and a camera found moved
   (`runtime.localization.camera_health`) gives no LED points from then on;
3. each blob undistorted and back-projected onto each LED plane the rig's patterns use (the
   robots' `height_m`), with its noise covariance in m^2 (the blob's centroid noise through the
   Jacobian of the pixel -> plane map there: lens distortion and obliquity) and its camera's
   calibration scale there (the calibration error grows towards the image corners);
4. each camera's robots identified on their own and every two cameras that found the same robot
   compared (`runtime.localization.overlap_check`): a camera that disagrees with all its
   neighbours is moved; a disagreement that names neither camera gives neither a fix;
5. the other cameras fused (`runtime.localization.camera_fusion`): points of different cameras
   closer than `merge_m` on a plane are one LED (an overlap), merged with information weights;
6. robots identified and their poses fitted (`runtime.localization.led_matching`; no fix from
   three LEDs a mirrored robot could show), each with a bound (`runtime.localization.fix_bound`:
   the fit's noise, its noise scale pooled over the robots of the frame set, and each
   contributing camera's calibration error, root sum of squares; an average of two suspect
   cameras as if one were off; plus the LED height and lean tolerances and the motion the frames'
   time spread allows: `runtime.localization.lab_tolerance`).

`localize_frame_set(rig, frames, health=...)` does that, pure but for the `CameraHealth` it
carries from one frame set to the next (for replay, `micad localize`, tests);
`LedLocalizer` runs it on live cameras behind `runtime.localization.localizer.Localizer`:
``await localizer.fix(robot_id, since_s)`` waits (in worker threads, never on the event loop)
for a frame set taken at or after `since_s`, skips a camera that stalls or dies (reported once,
in the log and in the result), reports a camera found moved once (a warning: stderr), and gives
that robot's fix or None (`why_no_fix` says why not). Every processed frame set is handed to
`on_result` (the executive records its images, blobs and fixes).
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace

import numpy as np

from calibration.camera_file import CameraCalibration
from calibration.led_patterns import mirror_triples
from calibration.markers import marker_array
from calibration.rig import Rig
from drivers.camera.frame import Frame
from drivers.camera.grabber import FrameGrabber
from drivers.camera.sized_source import SizedSource
from drivers.scout.defaults import SPEED_MPS
from runtime.localization.beacons import DEFAULT_BEACONS, BeaconCheck, BeaconParams, check_beacons
from runtime.localization.blob_rays import (
    CameraBlobs,
    camera_rows,
    floor_xy,
    rig_plane_points,
    rig_rows,
    undistorted_blobs,
)
from runtime.localization.blob_rays import plane_points as plane_points  # for this module's users
from runtime.localization.blobs import DEFAULT_PARAMS, Blob, BlobParams, detect_blobs_in
from runtime.localization.camera_fusion import fuse_cameras
from runtime.localization.camera_geometry import geometry
from runtime.localization.camera_health import CameraHealth
from runtime.localization.check_coverage import unchecked_floor
from runtime.localization.fix_bound import (
    DEFAULT_BOUND,
    BoundParams,
    fix_bound_m,
    gaussian_radius_m,
    pooled_scale,
)
from runtime.localization.frame_set_result import CameraView, FrameSetResult, MatchedLed
from runtime.localization.lab_tolerance import motion_m, tolerance_m
from runtime.localization.led_matching import DEFAULT_MATCH, MatchParams, identify
from runtime.localization.localizer import Fix
from runtime.localization.overlap_check import (
    DEFAULT_OVERLAP,
    OverlapParams,
    PairVerdict,
    compare,
    per_camera_positions,
    seen_by_others,
    single_fault_bound_m,
)
from runtime.localization.per_object import PerObject

#: a robot's LEDs lie within this of any of its LEDs (m): the lab patterns' 0.32 m across
_REACH_M = 0.35

log = logging.getLogger("micad.localizer")


@dataclass(frozen=True)
class LocalizerParams:
    """Everything the localizer's numbers depend on (px, metres)."""

    blobs: BlobParams = DEFAULT_PARAMS
    match: MatchParams = DEFAULT_MATCH
    bound: BoundParams = DEFAULT_BOUND
    #: points of two cameras closer than this on an LED plane are one LED
    merge_m: float = 0.015
    #: centroid error floor (px) added in quadrature to each blob's own noise estimate (the
    #: windowed centroid's pixel-phase bias: <= 0.005 px on the simulated 0.9 px PSF)
    floor_px: float = 0.005
    #: the calibration error assumed (rms, m on the LED plane) for a camera file that records
    #: none (no `floor.rms_m`): the issue's target for the floor calibration
    unknown_cal_rms_m: float = 0.003
    #: LED association tolerance: at least this many calibration rms (m)
    cal_tol_factor: float = 2.5
    #: points of two cameras this many calibration rms apart are still one LED (the cameras'
    #: errors differ most in the corners, where the overlaps are)
    cal_merge_factor: float = 4.0
    #: the calibration error grows towards the image corners (the lens model is least held
    #: there; a floor calibration's points thin out): its rms at image radius r (px from the
    #: principal point over half the image width) goes as 1 + cal_corner_slope x max(0, r -
    #: cal_corner_start), scaled to floor.rms_m over the image
    #: (runtime/localization/calibration_scale.py)
    cal_corner_start: float = 1.05
    cal_corner_slope: float = 10.0
    beacons: BeaconParams = DEFAULT_BEACONS
    overlap: OverlapParams = DEFAULT_OVERLAP
    #: a robot may move this fast (m/s) between the frames of one set (runtime/localization/
    #: lab_tolerance.py; `LedLocalizer` serves robots standing still since `since_s`: 0 there),
    #: and frames farther apart than `max_spread_s` are not one set
    robot_speed_m_s: float = SPEED_MPS
    max_spread_s: float = 0.1


DEFAULT_LOCALIZER = LocalizerParams()


def _cal_rms_m(cal: CameraCalibration, params: LocalizerParams) -> float:
    floor = cal.floor or {}
    value = floor.get("rms_m")
    return float(value) if value is not None else params.unknown_cal_rms_m


def camera_blobs(
    cal: CameraCalibration, blobs: list[Blob], params: LocalizerParams = DEFAULT_LOCALIZER
) -> CameraBlobs:
    """`CameraBlobs` of one camera's blobs (computed once per frame, used for every plane)."""
    und = _undistorted(cal, _blob_rows(blobs), params)
    return camera_rows(cal, und, np.arange(len(blobs)), params.floor_px)


def _blob_rows(blobs: list[Blob]) -> np.ndarray:
    """(n, 3) x, y (px) and centroid sigma (px) of blobs."""
    return np.array([(b.x_px, b.y_px, b.sigma_xy_px) for b in blobs], dtype=np.float64)


def _undistorted(cal: CameraCalibration, rows: np.ndarray, params: LocalizerParams):
    return undistorted_blobs(cal, rows, params.cal_corner_start, params.cal_corner_slope)


def localize_frame_set(
    rig: Rig,
    frames: Mapping[str, Frame],
    params: LocalizerParams = DEFAULT_LOCALIZER,
    health: CameraHealth | None = None,
) -> FrameSetResult:
    """Fixes of the robots that one frame set (camera id -> frame) shows, with the blobs and
    matched LEDs of each camera. `health` carries the moved cameras and overlap verdicts from
    one frame set to the next (updated here; a fresh one when None). Pure otherwise: the same
    frames and health give the same result."""
    if not frames:
        raise ValueError("a frame set needs at least one frame")
    cams = {cid: rig.camera(cid).calibration for cid in frames}
    found_blobs = detect_blobs_in([f.image for f in frames.values()], params.blobs)
    blobs = dict(zip(frames, found_blobs))
    health = CameraHealth() if health is None else health
    table = {cid: _undistorted(cams[cid], _blob_rows(b), params) for cid, b in blobs.items() if b}
    checks, newly, rows = _beacon_checks(rig, cams, blobs, table, health, params)
    leds = {cid: r for cid, r in rows.items() if len(r)}
    seen = rig_rows(cams, table, leds, params.floor_px) if leds else None
    found = []  # (plane points, match, each camera's own position of the robot)
    refused: list[str] = []
    verdicts: list[PairVerdict] = []
    planes = _planes(rig)
    for h, patterns in planes.patterns.items():
        if seen is None:
            continue
        xy, cov = rig_plane_points(seen, h)
        per_camera = [
            (cid, xy[lo:hi], cov[lo:hi], seen.seen.cal_scale[lo:hi], _cal_rms_m(cams[cid], params))
            for cid, (lo, hi) in zip(seen.cameras, seen.spans)
        ]
        # cameras that disagree (their calibration error) need wider merging and association
        cal = max(_cal_rms_m(cams[c[0]], params) for c in per_camera)
        tol = max(params.match.assoc_tol_m, params.cal_tol_factor * cal)
        match = replace(params.match, assoc_tol_m=tol, pair_tol_m=max(params.match.pair_tol_m, tol))
        positions = _own_positions(rig, cams, frames, per_camera, h, planes, match, params)
        plane_verdicts = compare(positions, params.overlap, params.robot_speed_m_s)
        verdicts += plane_verdicts
        newly.update(health.note_pairs(plane_verdicts))
        unclear = health.unresolved(plane_verdicts)
        disputed = health.disputed()  # not clear which moved: neither gives a point
        per_camera = [c for c in per_camera if c[0] not in health.moved and c[0] not in disputed]
        pts = fuse_cameras(per_camera, max(params.merge_m, params.cal_merge_factor * cal))
        if len(pts.xy) < params.match.min_leds:
            refused += unclear.values()
            continue
        res = identify(pts.xy, pts.sigma, patterns, match, planes.mirror)
        refused += res.refused + list(unclear.values())
        found += [
            (pts, m, positions.get(m.robot_id, []), plane_verdicts)
            for m in res.matches
            if m.robot_id not in unclear
        ]
    fixes, matched, chi2, dof = _fixes(rig, frames, cams, found, params, refused)
    views = {
        cid: CameraView(cid, f, tuple(blobs[cid]), tuple(_blob_index(matched[cid], rows.get(cid))))
        for cid, f in frames.items()
    }
    return FrameSetResult(
        t_s=min(f.t_s for f in frames.values()),
        fixes=fixes,
        views=views,
        refused=tuple(refused),
        noise_scale=(chi2 / dof if dof else 1.0, float(dof)),
        beacons=checks,
        verdicts=tuple(verdicts),
        moved=dict(health.moved),
        newly_moved=newly,
        disputed=health.disputed(),
    )


@dataclass(frozen=True)
class _Planes:
    """A rig's LED patterns as every frame set uses them: per LED plane (height, m, rising)
    robot id -> LEDs (n, 2; m), and the LED triples a mirrored robot could show
    (calibration.led_patterns.mirror_triples)."""

    patterns: dict[float, dict[str, np.ndarray]]
    mirror: dict[str, frozenset]


_PLANES: PerObject[_Planes] = PerObject(16)


def _planes(rig: Rig) -> _Planes:
    """`_Planes` of a rig's patterns, once per rig."""
    return _PLANES.get(rig.patterns, lambda: _planes_of(rig.patterns))


def _planes_of(patterns) -> _Planes:
    by_height = {
        h: {p.robot_id: p.leds_m for p in patterns if p.height_m == h}
        for h in sorted({p.height_m for p in patterns})
    }
    return _Planes(by_height, mirror_triples(patterns))


def _own_positions(rig, cams, frames, per_camera, height_m, planes, match, params):
    """Where each camera alone puts the robots it sees near another camera's image
    (runtime/localization/overlap_check.py `per_camera_positions`), for the overlap verdicts."""
    if len(per_camera) < 2:
        return {}
    # only points another camera may see too need a camera's own identification
    near = seen_by_others(cams, {c[0]: c[1] for c in per_camera}, height_m, _REACH_M)
    own = {
        c[0]: (np.where(near[c[0]][:, None], c[1], np.nan), _sigma(c[2]), c[3])
        for c in per_camera
        if near[c[0]].sum() >= 3
    }
    # one camera's own positions meet no other's: no verdict, and no single-fault bound (that
    # needs two cameras apart), so they need not be found
    if len(own) < 2:
        return {}
    return per_camera_positions(
        own,
        planes.patterns[height_m],
        _rms_of(cams, params),
        match,
        planes.mirror,
        lambda c, rid, xy: tolerance_m(rig.pattern(rid), xy, [geometry(cams[c]).centre_m]),
        {cid: frames[cid].t_s for cid in own},
    )


def _sigma(cov: np.ndarray) -> np.ndarray:
    return np.sqrt(0.5 * (cov[:, 0, 0] + cov[:, 1, 1]))


def _rms_of(cams: Mapping[str, CameraCalibration], params: LocalizerParams) -> dict[str, float]:
    return {cid: _cal_rms_m(cal, params) for cid, cal in cams.items()}


def _blob_index(matched: list[MatchedLed], rows) -> list[MatchedLed]:
    """Matches of a camera's LED blobs, their blob index into all its blobs (beacons too)."""
    if rows is None:
        return matched
    return [MatchedLed(int(rows[m.blob_index]), m.robot_id, m.led_index) for m in matched]


def _beacon_checks(rig, cams, blobs, table, health: CameraHealth, params: LocalizerParams):
    """Each camera's beacon check (runtime/localization/beacons.py), the cameras newly found
    moved (and why), and per camera the indices of its blobs that may be robots' LEDs (none of
    a moved camera's; never a beacon's). `table`: each camera's `UndistortedBlobs`."""
    beacons = _beacon_array(rig.beacons)
    checks: dict[str, BeaconCheck] = {}
    rows: dict[str, np.ndarray] = {}
    for cid, found in blobs.items():
        if len(beacons) and found:
            cal, und = cams[cid], table[cid]
            checks[cid] = check_beacons(
                cid,
                cal,
                und.rows[:, :2],
                und.rows[:, 2],
                beacons,
                _cal_rms_m(cal, params),
                lambda i, und=und: und.cal_scale[i],
                params.beacons,
                lambda i, z, cal=cal, und=und: floor_xy(cal, und, i, z),
            )
        keep = np.ones(len(found), dtype=bool)
        if cid in checks:
            keep[list(checks[cid].blob_indices)] = False
        rows[cid] = keep.nonzero()[0]
    newly = health.note_beacons(checks.values())
    for cid in health.moved:
        if cid in rows:
            rows[cid] = np.zeros(0, dtype=int)
    return checks, newly, rows


_BEACONS: PerObject[np.ndarray] = PerObject(16)


def _beacon_array(beacons) -> np.ndarray:
    """`marker_array` of a rig's beacons, once per rig."""
    return _BEACONS.get(beacons, lambda: marker_array(beacons))


def _fixes(rig, frames, cams, found, params: LocalizerParams, refused: list[str]):
    """The fixes of the matches `found` (plane points, match, cameras' own positions and their
    verdicts), the matched LEDs per camera, and the frame set's chi^2 and degrees of freedom."""
    # one noise scale for the frame set: the robots share cameras and noise
    chi2 = sum(float(np.sum((m.residuals_m / p.sigma[m.point_index]) ** 2)) for p, m, _, _ in found)
    dof = sum(2 * m.n_leds - 3 for _, m, _, _ in found)
    scale2, dof_all = pooled_scale(chi2, dof, params.bound.prior_dof)
    fixes: dict[str, Fix] = {}
    matched: dict[str, list[MatchedLed]] = {cid: [] for cid in frames}
    for pts, m, positions, verdicts in found:
        idx = np.asarray(m.point_index, dtype=int)
        cols = pts.used(idx)
        used = sorted(pts.cameras[c] for c in cols)
        cols = np.array([pts.cameras.index(c) for c in used])
        leds = rig.pattern(m.robot_id).leds_m[m.led_index]
        bound = fix_bound_m(
            leds,
            m.heading_rad,
            pts.cov[idx],
            scale2,
            dof_all,
            pts.shares(idx, cols),
            [_cal_rms_m(cams[c], params) for c in used],
            params.bound,
        )
        xy = np.array([m.x_m, m.y_m])
        bound = max(
            bound, single_fault_bound_m(xy, tuple(used), positions, verdicts, params.overlap)
        )
        times = [frames[c].t_s for c in used]
        if max(times) - min(times) > params.max_spread_s:
            refused.append(
                f"{m.robot_id}: frames of {', '.join(used)} {1e3 * (max(times) - min(times)):.0f}"
                f" ms apart (at most {1e3 * params.max_spread_s:.0f} ms): not fused"
            )
            continue
        centres = [geometry(cams[c]).centre_m for c in used]
        bound += tolerance_m(rig.pattern(m.robot_id), pts.xy[idx], centres)
        bound += motion_m(times, params.robot_speed_m_s)
        fixes[m.robot_id] = Fix(
            robot_id=m.robot_id,
            x_m=float(m.x_m),
            y_m=float(m.y_m),
            heading_rad=float(m.heading_rad),
            bound_m=float(bound),
            time_s=min(frames[c].t_s for c in used),
            leds_used=m.n_leds,
            cameras_used=tuple(used),
            heading_bound_rad=heading_bound_rad(leds, bound),
        )
        for i, led in zip(m.point_index.tolist(), m.led_index.tolist()):
            for c, b in pts.sources[i]:
                matched[c].append(MatchedLed(b, m.robot_id, led))
    return fixes, matched, chi2, dof


def still(params: LocalizerParams) -> LocalizerParams:
    """`params` for frame sets of robots standing still: every frame `LedLocalizer` serves was
    taken at or after `since_s`, when the robot asking had stopped (the seam's contract), so
    there is no motion between the frames of a set to allow for (a run's RUN_DIR/frames too)."""
    return replace(params, robot_speed_m_s=0.0, max_spread_s=math.inf)


def no_fix_reason(result: FrameSetResult, robot_id: str) -> str:
    """Why a frame set gave `robot_id` no fix: its refusals, the moved and missing cameras."""
    parts = [r for r in result.refused if r.startswith(f"{robot_id}:")]
    parts += [f"{cid} moved (no fix from it until it is recalibrated)" for cid in result.moved]
    parts += [f"no fix from {cid}: {why}" for cid, why in result.disputed.items()]
    parts += [f"{cid} missing" for cid in result.missing]
    return "; ".join(parts) if parts else f"{robot_id}: not found by the cameras"


def heading_bound_rad(leds_m: np.ndarray, bound_m: float) -> float:
    """A bound on a fit's heading error (rad): a heading error of a rotates the LEDs about their
    centroid by a * r, so LEDs known within `bound_m` pin it to bound_m / r_rms (r_rms: the
    rms distance of the used LEDs from their centroid). Conservative: `bound_m` also holds the
    calibration error, which moves all LEDs alike and turns none of them."""
    d = leds_m - leds_m.sum(axis=0) / len(leds_m)
    r = np.sqrt((d * d).sum(axis=1))
    return float(bound_m / max(math.sqrt(float((r * r).sum()) / len(r)), 1e-3))


def rig_frame_period_s(rig: Rig, default_fps: float = 15.0) -> float:
    """The frame period (s) of the rig's cameras: of the slowest camera's `settings.fps`."""
    periods = [c.frame_period_s for c in rig.cameras if c.frame_period_s is not None]
    return max(periods) if periods else 1.0 / default_fps


class LedLocalizer:
    """`runtime.localization.localizer.Localizer` over live cameras.

    `cameras`: `FrameGrabber`s (started by their owner) or camera sources (`read`/`close`;
    wrapped in grabbers that this localizer starts and closes, and that pass on no frame stamped
    off its camera's frame clock of `settings.fps`), as a sequence or a mapping by camera id.
    `clock` is the executive's clock (frames carry its times; `since_s` is on it).
    `fix_timeout_s` bounds the wait for a frame set; once one camera has delivered, the others
    get `grace_s` more (default 3 frame periods: a camera one frame late, or rendering slowly on
    a busy simulator, still joins), then they are skipped for this set.
    `on_camera(camera_id, why)` is told (on the caller's event loop) when a camera is first
    skipped (`why` says why) and when it delivers into a frame set again (`why` None): its
    frames are on its clock again, after a stall or a stream reopened.
    """

    def __init__(
        self,
        rig: Rig,
        cameras,
        *,
        clock: Callable[[], float] = time.monotonic,
        fix_timeout_s: float = 1.0,
        grace_s: float | None = None,
        params: LocalizerParams = DEFAULT_LOCALIZER,
        on_result: Callable[[FrameSetResult], None] | None = None,
        read_timeout_s: float = 1.0,
        on_camera: Callable[[str, str | None], None] | None = None,
    ) -> None:
        if not fix_timeout_s > 0:
            raise ValueError(f"fix_timeout_s {fix_timeout_s}: expected a positive time (s)")
        gaussian_radius_m(np.eye(2), params.bound.quantile)  # tabulated now, not at the 1st fix
        mirror_triples(rig.patterns)  # likewise
        self.rig = rig
        self.clock = clock
        self.fix_timeout_s = float(fix_timeout_s)
        self.params = params
        self._still = still(params)
        self.on_result = on_result
        self.on_camera = on_camera
        self.grace_s = 3.0 * rig_frame_period_s(rig) if grace_s is None else float(grace_s)
        items = cameras.values() if isinstance(cameras, Mapping) else cameras
        self._grabbers: dict[str, FrameGrabber] = {}
        self._own: list[FrameGrabber] = []
        items = list(items)
        for c in items:
            rig.camera(c.camera_id)  # a camera the rig has no calibration for is an error
        for c in items:
            if hasattr(c, "frame_after"):
                g = c
            else:
                cam = rig.camera(c.camera_id)  # a frame of another size: the camera is dead
                c = SizedSource(
                    c, cam.calibration.image_size, f"image_size of {cam.calibration_path}"
                )
                period = cam.frame_period_s
                g = FrameGrabber(c, read_timeout_s=read_timeout_s, period_s=period)
                self._own.append(g)
                g.start()
            self._grabbers[g.camera_id] = g
        self._executor = concurrent.futures.ThreadPoolExecutor(
            max_workers=len(self._grabbers) + 2, thread_name_prefix="led-localizer"
        )
        self._pending: dict[str, concurrent.futures.Future] = {}
        self._reported: dict[str, str] = {}
        self._lock: tuple[asyncio.AbstractEventLoop, asyncio.Lock] | None = None
        self.latest: FrameSetResult | None = None
        self.frame_sets = 0
        #: the moved cameras and overlap verdicts so far (runtime/localization/camera_health.py)
        self.health = CameraHealth()
        #: what no beacon and no overlap can check (said once, at the start)
        self.unchecked = unchecked_floor(rig)
        if self.unchecked.area_m2 > 0:
            log.warning("localizer: %s", self.unchecked.describe())
        #: executive-clock seconds from `since_s` to the last fix answered (the fix latency)
        self.last_latency_s: float | None = None

    async def fix(self, robot_id: str, since_s: float) -> Fix | None:
        """The fix of `robot_id` from a frame set taken at or after `since_s`, or None (no
        camera delivered within `fix_timeout_s`, or the robot was not found in it)."""
        self.rig.pattern(robot_id)
        result = await self.frame_set_after(since_s)
        self.last_latency_s = self.clock() - since_s
        return None if result is None else result.fixes.get(robot_id)

    def why_no_fix(self, robot_id: str) -> str | None:
        """Why the latest frame set gave `robot_id` no fix, naming moved cameras (None: it
        gave one, or there was no frame set)."""
        result = self.latest
        if result is None or robot_id in result.fixes:
            return None
        return no_fix_reason(result, robot_id)

    async def frame_set_after(self, since_s: float) -> FrameSetResult | None:
        """The processed frame set taken at or after `since_s` (shared by concurrent callers:
        the three robots asking at the end of one step cost one frame set), or None."""
        loop = asyncio.get_running_loop()
        if self._lock is None or self._lock[0] is not loop:  # a lock belongs to one event loop
            self._lock = (loop, asyncio.Lock())
        async with self._lock[1]:
            if self.latest is not None and self.latest.t_s >= since_s:
                return self.latest
            frames, missing = await self._gather(since_s)
            if not frames:
                return None
            result = await loop.run_in_executor(
                self._executor, localize_frame_set, self.rig, frames, self._still, self.health
            )
            result = replace(result, missing=missing)
            for why in result.newly_moved.values():
                log.warning("%s", why)  # once per camera: it stays moved
            self.latest = result
            self.frame_sets += 1
            if self.on_result is not None:
                try:
                    self.on_result(result)
                except Exception:  # a recorder's failure must not cost the fix
                    log.exception("on_result hook failed")
            return result

    async def _gather(self, since_s: float) -> tuple[dict[str, Frame], dict[str, str]]:
        loop = asyncio.get_running_loop()
        start = time.monotonic()
        deadline = start + self.fix_timeout_s
        missing: dict[str, str] = {}
        waits: dict[asyncio.Future, str] = {}
        for cid, g in self._grabbers.items():
            if g.dead:
                missing[cid] = g.failed or f"camera {cid} is dead"
                continue
            pending = self._pending.get(cid)
            if pending is not None and not pending.done():
                # an earlier request still waits on this camera (one reader per camera): wait
                # for its frame too; it serves when it is new enough, else a fresh request
                waits[asyncio.wrap_future(pending, loop=loop)] = cid
                continue
            fut = self._executor.submit(g.frame_after, since_s, self.fix_timeout_s)
            self._pending[cid] = fut
            waits[asyncio.wrap_future(fut, loop=loop)] = cid
        frames: dict[str, Frame] = {}
        left = set(waits)
        while left:
            timeout = deadline - time.monotonic()
            if timeout <= 0:
                break
            done, left = await asyncio.wait(
                left, timeout=timeout, return_when=asyncio.FIRST_COMPLETED
            )
            for d in done:
                cid = waits[d]
                frame = d.result()
                if frame is not None and frame.t_s >= since_s:
                    frames[cid] = frame
                elif frame is not None and deadline - time.monotonic() > 0:
                    # an earlier request's frame, older than this one wants: ask again
                    fut = self._executor.submit(
                        self._grabbers[cid].frame_after, since_s, deadline - time.monotonic()
                    )
                    self._pending[cid] = fut
                    again = asyncio.wrap_future(fut, loop=loop)
                    waits[again] = cid
                    left.add(again)
            if frames:  # one camera delivered: the others get a grace period, not the timeout
                deadline = min(deadline, max(time.monotonic(), start) + self.grace_s)
        for cid in waits.values():
            if cid not in frames:
                g = self._grabbers[cid]
                missing[cid] = g.failed or (
                    f"camera {cid}: no frame at or after {since_s:.3f} s "
                    f"within {time.monotonic() - start:.2f} s (stalled)"
                )
        self._report(frames, missing)
        return frames, missing

    def _report(self, frames: Mapping[str, Frame], missing: Mapping[str, str]) -> None:
        """Log a camera's failure once, and its recovery (both to `on_camera` too)."""
        for cid, why in missing.items():
            if cid not in self._reported:
                log.warning("localizer: skipping %s", why)
                self._reported[cid] = why
                self._tell(cid, why)
        for cid in frames:
            if self._reported.pop(cid, None) is not None:
                log.warning("localizer: camera %s is back: its frames are on its clock again", cid)
                self._tell(cid, None)

    def _tell(self, camera_id: str, why: str | None) -> None:
        if self.on_camera is not None:
            try:
                self.on_camera(camera_id, why)
            except Exception:  # a reporting hook must not cost the fix
                log.exception("on_camera hook failed")

    @property
    def reported(self) -> dict[str, str]:
        """Cameras currently reported as stalled or dead, and why."""
        return dict(self._reported)

    def close(self) -> None:
        for g in self._own:
            g.close()
        self._executor.shutdown(wait=False, cancel_futures=True)
