"""How many steps a plan has, said one way everywhere: "108 steps (7 approach, 100 push, 1 grasp)".

A plan's steps are all of `plan.steps`: the approach (steps[0] is where the robots stand when a
run begins, then the robots' way to their discs), the Algorithm 1 pushes and the final grasp.
Every command that reports a count (`plan`, `verify`, `show`, `run`, `review`) phrases it with
`StepCounts.phrase` and, in JSON, reports `StepCounts.to_json()`: "steps" (all of them) and
"step_kinds" (every kind, zeros included, so a script finds the same keys for every plan).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from plans.plan import StepKind

if TYPE_CHECKING:
    from plans.plan import Plan


@dataclass(frozen=True)
class StepCounts:
    """`total` steps; `kinds` (kind, count) for every known kind in plan order (approach, push,
    grasp), then any other kind met, in the order met."""

    total: int
    kinds: tuple[tuple[str, int], ...]

    def count(self, kind: str) -> int:
        return dict(self.kinds).get(str(kind), 0)

    def phrase(self) -> str:
        """'108 steps (7 approach, 100 push, 1 grasp)'; kinds with no step are left out."""
        parts = ", ".join(f"{n} {kind}" for kind, n in self.kinds if n)
        return f"{_steps(self.total)}" + (f" ({parts})" if parts else "")

    def progress(self, done: int) -> str:
        """'12 of 108 steps (7 approach, 100 push, 1 grasp) done'."""
        return f"{int(done)} of {self.phrase()} done"

    def to_json(self) -> dict[str, Any]:
        """{"steps": 108, "step_kinds": {"approach": 7, "push": 100, "grasp": 1}}."""
        return {"steps": self.total, "step_kinds": dict(self.kinds)}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> StepCounts:
        """The counts `to_json` wrote, from a JSON summary holding "steps" and, unless it is an
        older one, "step_kinds" (without it the phrase is just "108 steps")."""
        kinds = data.get("step_kinds") or {}
        return cls(int(data["steps"]), tuple((str(k), int(n)) for k, n in kinds.items()))


def count_steps(kinds: Iterable[str]) -> StepCounts:
    """The counts of a sequence of step kinds (`Step.kind` of each step, in any order)."""
    seen = Counter(str(k) for k in kinds)
    known = [(k.value, seen.pop(k.value, 0)) for k in StepKind]
    return StepCounts(sum(n for _, n in known) + sum(seen.values()), (*known, *seen.items()))


def plan_step_counts(plan: Plan) -> StepCounts:
    """The counts of every step of `plan`."""
    return count_steps(s.kind for s in plan.steps)


def _steps(n: int) -> str:
    return f"{n} step" if n == 1 else f"{n} steps"
