"""Total-degree homotopy continuation: every isolated root of a square polynomial system.

The paper solved the double-contact equations "using homotopy continuation [34]"; this is the
textbook version in numpy. For a system F of n polynomials of degrees d_1..d_n, the start
system G_k(x) = (x_k / scale)^d_k - 1 has prod(d_k) known roots. Each is tracked from tau = 0
to 1 along

    H(x, tau) = (1 - tau) * gamma * G(x) + tau * F(x)

with a random complex `gamma` (the "gamma trick": with probability one no path meets a
singularity before tau = 1). All paths are tracked at once (batched numpy) with an Euler
predictor and a Newton corrector under a per-path adaptive step; paths that diverge go to
roots at infinity and are dropped. By Bezout's theorem the finite endpoints include every
isolated root of F.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

#: F(X) and its Jacobian for a batch X of shape (m, n) -> (m, n) and (m, n, n), complex. The
#: solver needs both wherever it needs one, so a system computes what they share once.
System = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]

#: Endpoint norm (in units of `scale`) above which a path counts as going to infinity.
DIVERGED_NORM = 1e7
#: The angle of gamma, numpy's default_rng(seed).uniform(0, 2 pi), for the seeds used: drawing
#: it imports numpy.random, which costs the planner's start more than the number is worth
#: (tests/plans/test_micad.py checks the values against the generator).
GAMMA_ANGLES = {1: float.fromhex("0x1.9ba1a1c011fe0p+1")}


def solve_all(
    system: System,
    degrees: tuple[int, ...],
    *,
    scale: float = 1.0,
    seed: int = 1,
    tol: float = 1e-12,
    max_steps: int = 3000,
) -> list[np.ndarray]:
    """All finite complex roots of the system F (deduplicated), each polished by Newton.

    `scale` is the typical magnitude of a root; `seed` fixes gamma so results repeat."""
    angle = GAMMA_ANGLES.get(seed)
    if angle is None:
        angle = np.random.default_rng(seed).uniform(0, 2 * np.pi)
    gamma = np.exp(1j * angle)
    deg = np.array(degrees, dtype=int)
    n = len(deg)

    def g(x):
        return (x / scale) ** deg - 1.0

    diag, deg_1 = np.arange(n), deg - 1

    def g_jac(x):
        out = np.zeros(x.shape + (n,), dtype=complex)
        out[:, diag, diag] = deg * (x / scale) ** deg_1 / scale
        return out

    def h_x(x, tau, jac_x):
        """dH/dx at (x, tau), F's Jacobian at x being `jac_x`."""
        return (1 - tau)[:, None, None] * gamma * g_jac(x) + tau[:, None, None] * jac_x

    def h(x, tau):
        """H(x, tau) and dH/dx."""
        f_x, jac_x = system(x)
        return (1 - tau)[:, None] * gamma * g(x) + tau[:, None] * f_x, h_x(x, tau, jac_x)

    grids = [scale * np.exp(2j * np.pi * np.arange(d) / d) for d in deg]
    x = np.array(np.meshgrid(*grids, indexing="ij")).reshape(n, -1).T.astype(complex)
    m = len(x)
    tau = np.zeros(m)
    dt = np.full(m, 0.02)
    alive = np.ones(m, dtype=bool)
    for _ in range(max_steps):
        run = alive & (tau < 1.0)
        if not run.any():
            break
        idx = np.nonzero(run)[0]
        xs, ts = x[idx], tau[idx]
        step = np.minimum(dt[idx], 1.0 - ts)
        with np.errstate(all="ignore"):
            f_x, jac_x = system(xs)
            velocity = -_solve(h_x(xs, ts, jac_x), f_x - gamma * g(xs))
            guess = xs + step[:, None] * velocity
            t_new = ts + step
            ok, y = _correct(h, guess, t_new, np.linalg.norm(xs, axis=1) + scale)
        accept = ok & np.all(np.isfinite(y), axis=1)
        acc, rej = idx[accept], idx[~accept]
        x[acc], tau[acc] = y[accept], t_new[accept]
        dt[acc] = np.minimum(dt[acc] * 1.6, 0.1)
        dt[rej] *= 0.5
        alive[rej[dt[rej] < 1e-13]] = False
        alive[acc[np.linalg.norm(x[acc], axis=1) > DIVERGED_NORM * scale]] = False
    done = alive & (tau >= 1.0)
    roots: list[np.ndarray] = []
    for r in x[done]:
        r = _newton(system, r, tol)
        if not np.all(np.isfinite(r)) or np.linalg.norm(r) > DIVERGED_NORM * scale:
            continue
        if all(np.linalg.norm(r - q) > 1e-8 * max(scale, np.linalg.norm(q)) for q in roots):
            roots.append(r)
    return roots


def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Batched solve that yields nan rows (instead of raising) for singular matrices."""
    try:
        return np.linalg.solve(a, b[..., None])[..., 0]
    except np.linalg.LinAlgError:
        out = np.full(b.shape, np.nan, dtype=complex)
        for k in range(len(a)):
            try:
                out[k] = np.linalg.solve(a[k], b[k])
            except np.linalg.LinAlgError:
                pass
        return out


def _correct(h, x, tau, size, iters: int = 4):
    """Newton at fixed tau; a path is accepted only when the correction contracts tightly,
    i.e. the predictor stayed in the basin of this path."""
    ok = np.zeros(len(x), dtype=bool)
    for _ in range(iters):
        value, derivative = h(x, tau)
        step = _solve(derivative, value)
        x = x - step
        norm = np.linalg.norm(step, axis=1)
        ok = norm < 1e-10 * size
        if ok.all():
            break
    ok |= norm < 1e-7 * size
    return ok, x


def _newton(system: System, x: np.ndarray, tol: float, iters: int = 50) -> np.ndarray:
    for _ in range(iters):
        f_x, jac_x = system(x[None])
        step = _solve(jac_x, f_x)[0]
        if not np.all(np.isfinite(step)):
            return x  # singular root: keep the tracked endpoint
        x = x - step
        if np.linalg.norm(step) <= tol * max(1.0, np.linalg.norm(x)):
            break
    return x
