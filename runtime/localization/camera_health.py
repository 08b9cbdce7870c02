"""Which cameras still see the floor where their calibration says: the moved cameras of a run.

Evidence, frame set by frame set (runtime/localization/led_localizer.py gathers it):

* beacons (runtime/localization/beacons.py): a camera whose beacons are off by more than their
  stated error allows has moved;
* overlaps (runtime/localization/overlap_check.py): the latest verdict of every two cameras that
  saw the same robot. A camera that disagrees with every neighbour, at least two of them, while
  none of those neighbours disagrees with another camera, has moved (in a row of three, the
  middle camera disagreeing on both sides). An end camera and its one neighbour disagreeing is
  not clear: neither gives a fix for the robots they disagree on, nor any other while their latest
  verdict disagrees (`disputed`), and beacons would decide it.

A moved camera stays moved for the life of the localizer (until it is recalibrated: a new rig);
`note` returns the cameras newly found moved, each with one line saying why (the localizer
reports each once).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

from runtime.localization.beacons import BeaconCheck
from runtime.localization.overlap_check import PairVerdict


@dataclass
class CameraHealth:
    """The moved cameras and the overlap verdicts so far (mutable: one per localizer)."""

    moved: dict[str, str] = field(default_factory=dict)  # camera -> why
    pairs: dict[tuple[str, str], PairVerdict] = field(default_factory=dict)

    def note_beacons(self, checks: Iterable[BeaconCheck]) -> dict[str, str]:
        """Cameras whose beacons say they moved (newly), and why."""
        new = {}
        for c in checks:
            if c.moved and c.camera not in self.moved:
                new[c.camera] = (
                    f"{c.camera} moved since its calibration: {c.describe()}; its frames are "
                    "no longer used"
                )
        self.moved.update(new)
        return new

    def note_pairs(self, verdicts: Iterable[PairVerdict]) -> dict[str, str]:
        """Record the overlap verdicts; cameras they now show moved (newly), and why."""
        for v in verdicts:
            if v.a not in self.moved and v.b not in self.moved:
                self.pairs[(v.a, v.b)] = v
        new = {}
        for cam in sorted({c for pair in self.pairs for c in pair} - set(self.moved)):
            mine = [v for k, v in self.pairs.items() if cam in k and not self._gone(k)]
            if len(mine) < 2 or any(v.agree for v in mine):
                continue
            others = {v.b if v.a == cam else v.a for v in mine}
            if any(
                not v.agree
                for k, v in self.pairs.items()
                if cam not in k and not self._gone(k) and others & set(k)
            ):
                continue
            new[cam] = (
                f"{cam} moved since its calibration: it disagrees with every camera it "
                f"overlaps, which agree with the others ({'; '.join(v.describe() for v in mine)}); "
                "its frames are no longer used"
            )
        self.moved.update(new)
        return new

    def _gone(self, pair: tuple[str, str]) -> bool:
        return pair[0] in self.moved or pair[1] in self.moved

    def disputed(self) -> dict[str, str]:
        """Cameras whose latest verdict with a camera not known to have moved is a
        disagreement: it is not clear which of the two moved, so neither gives a fix."""
        out: dict[str, str] = {}
        for (a, b), v in sorted(self.pairs.items()):
            if v.agree or self._gone((a, b)):
                continue
            why = f"{v.describe()}: not clear which moved (beacons would decide it)"
            out.setdefault(a, why)
            out.setdefault(b, why)
        return out

    def unresolved(self, verdicts: Iterable[PairVerdict]) -> dict[str, str]:
        """robot id -> why it gets no fix: two cameras disagree on it and neither is known to
        have moved (never one of them picked)."""
        out: dict[str, str] = {}
        for v in verdicts:
            if v.agree or v.a in self.moved or v.b in self.moved:
                continue
            out.setdefault(
                v.robot_id,
                f"{v.robot_id}: none: {v.describe()}: one of them moved, and it is not clear "
                "which (beacons would decide it)",
            )
        return out
