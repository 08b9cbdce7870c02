"""The judge proves the discs a plan declares (plans/disc_proof.py): the shipped discs and
smaller ones are proven capture discs, inflated ones are refused by `micad verify` (exit 1,
naming the field and the radius the geometry allows), and robots anywhere in proven discs are
caged by the judge itself."""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from plans.cage import judge_capture
from plans.disc_proof import (
    ALLOWED_RESOLUTION_M,
    allowed_radius_m,
    clear_radius_m,
    declared_discs_problem,
    discs_cage,
)
from plans.plan import load_plan, save_plan
from plans.verify import verify_plan

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "plans" / "examples"


@pytest.fixture(scope="module")
def lab_plan():
    return load_plan(EXAMPLES / "lab.yaml")


def geometry(plan):
    return plan.scene.object.array(), plan.scene.robot_radius_m, np.array(plan.micads.centers)


def with_radius(plan, radius_m: float, path: Path) -> Path:
    """The plan with `micads.radius_m` changed and its content hash recomputed (save_plan), as
    anyone editing the file can do."""
    micads = dataclasses.replace(plan.micads, radius_m=radius_m)
    save_plan(dataclasses.replace(plan, micads=micads), path)
    return path


def verify_cli(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "runtime.cli", "verify", str(path), "--jobs", "1"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.parametrize("name", ["lab", "open", "corridor"])
def test_the_shipped_discs_are_proven_capture_discs(name):
    plan = load_plan(EXAMPLES / f"{name}.yaml")
    v, rho, centers = geometry(plan)
    assert declared_discs_problem(v, rho, centers, plan.micads.radius_m) is None


def test_a_rehashed_plan_with_inflated_discs_is_refused_by_verify(lab_plan, tmp_path):
    big = with_radius(lab_plan, 0.5, tmp_path / "big.yaml")
    assert load_plan(big).micads.radius_m == 0.5  # the hash matches: only the judge can refuse
    proc = verify_cli(big)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "NOT certified" in proc.stdout and "micads.radius_m" in proc.stdout
    allowed = float(re.search(r"allows at most ([0-9.]+) m", proc.stdout).group(1))
    # the discs at the declared centres are tangent to the grown edges: the allowed radius is
    # the one the MICaD construction found, never more
    assert lab_plan.micads.radius_m - 1e-6 <= allowed <= lab_plan.micads.radius_m


def test_a_rehashed_plan_with_a_smaller_disc_passes_the_disc_proof(lab_plan, tmp_path):
    r = 0.9 * lab_plan.micads.radius_m
    v, rho, centers = geometry(lab_plan)
    assert declared_discs_problem(v, rho, centers, r) is None
    small = with_radius(lab_plan, r, tmp_path / "small.yaml")
    proc = verify_cli(small)
    # the discs pass; the steps then fail (targets were chosen in the larger discs), by step
    assert "micads." not in proc.stdout, proc.stdout
    assert re.search(r"NOT certified .*: step \d+ \(push\)", proc.stdout), proc.stdout
    cert = verify_plan(load_plan(small))
    assert not cert.certified and cert.first_failure is not None


def test_discs_the_cage_test_cannot_prove_are_refused_with_the_largest_proven_radius(lab_plan):
    # discs tangent at the same contacts but 1.6 times larger: off the object, not caging
    v, rho, centers = geometry(lab_plan)
    contacts, r0 = np.array(lab_plan.micads.contacts), lab_plan.micads.radius_m
    big_r = 1.6 * r0
    far = contacts + (centers - contacts) * (big_r / r0)
    assert clear_radius_m(v, rho, far) >= big_r - 1e-9
    assert not discs_cage(v, rho, far, big_r)
    reason = declared_discs_problem(v, rho, far, big_r)
    assert reason is not None and reason.startswith("micads.radius_m")
    allowed = allowed_radius_m(v, rho, far, big_r)
    assert 0 < allowed < big_r
    assert discs_cage(v, rho, far, allowed)
    assert not discs_cage(v, rho, far, allowed + 2 * ALLOWED_RESOLUTION_M)
    assert f"{np.floor(allowed * 1e6) / 1e6:.6f}" in reason


def test_robots_anywhere_in_proven_discs_are_caged_by_the_judge(lab_plan):
    v, rho, centers = geometry(lab_plan)
    r = lab_plan.micads.radius_m
    rng = np.random.default_rng(3)
    for _ in range(6):
        ang = rng.uniform(0, 2 * np.pi, 3)
        rad = r * np.sqrt(rng.uniform(0.5, 1.0, 3)) * (1 - 1e-6)  # off the grasp: room to slice
        q = centers + rad[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        verdict = judge_capture(v, rho, q, (0.0, 0.0, 0.0))
        assert verdict.caged, (q.tolist(), verdict.reason)


def test_centres_inside_the_object_have_no_capture_disc(lab_plan):
    v, rho, centers = geometry(lab_plan)
    inside = np.tile(v.mean(axis=0), (3, 1))
    assert clear_radius_m(v, rho, inside) == -np.inf
    reason = declared_discs_problem(v, rho, inside, 0.01)
    assert reason is not None and reason.startswith("micads.centers")
