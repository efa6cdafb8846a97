"""Multi-start, gradient-based, constrained optimisation of selection criteria (the only nlopt user).

The thesis maximises EI with 25-40 random restarts of NLOPT's SQP or MMA under box bounds and
smooth nonlinear inequality constraints (sections 3.3.3 and 4.3.1, constraints 3.6-3.9), and
selects policies offline in a neighbourhood of a given θ (Alg. 4). `optimize` does the former,
`minimize_local` the latter; `optimize_screened` (the criterion searches since issue 25) values
hundreds of quasi-random candidates in one vectorised call and runs NLOPT from the best few.

Guarantees:
* Never an infeasible answer: every point a local run evaluated is a candidate, but one is only
  accepted when it lies in the box and satisfies ``c(x) <= feas_tol``. If nothing feasible was
  found at all — no feasible start after rejection sampling, and no local run reached the
  feasible set — `NoFeasiblePoint` (a ValueError) is raised rather than a point returned, so a
  returned `OptResult` always has ``feasible=True`` (the field is kept for records).
* NLOPT's RoundoffLimited, ForcedStop and generic failures end one local run; the best feasible
  point seen so far is kept. Exceptions raised by the user's ``fun``/``constraints`` propagate.
* Randomness comes only from ``rng``: equal seeds give equal results.

numpy/scipy/nlopt only.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import nlopt
import numpy as np
from numpy.typing import ArrayLike

Array = np.ndarray
Objective = Callable[[Array], tuple[float, Array]]
Constraints = Callable[[Array], tuple[Array, Array]]
Sampler = Callable[[np.random.Generator, int], Array]

_METHODS = {"slsqp": nlopt.LD_SLSQP, "mma": nlopt.LD_MMA}
#: Constraint tolerance handed to NLOPT; acceptance uses the (looser) ``feas_tol``.
_NLOPT_CTOL = 1e-10
#: Rejection-sampling rounds for feasible start points before giving up on more.
_SAMPLE_ROUNDS = 20


class NoFeasiblePoint(ValueError):
    """No point satisfying the bounds and constraints was found (sampled or optimised)."""


@dataclass
class OptResult:
    """Result of `optimize` / `minimize_local`.

    Attributes:
        x: the best feasible point, shape (D,).
        f: its objective value, in the caller's sense (not negated when ``maximize``).
        n_evals: calls of ``fun`` (value + gradient).
        n_starts: local optimisations run.
        feasible: always True for a returned result (see the module docstring).
        n_screened: candidates valued by ``batch_fun`` to choose the starts.
    """

    x: Array
    f: float
    n_evals: int
    n_starts: int
    feasible: bool
    n_screened: int = 0


@dataclass
class _Problem:
    lower: Array
    upper: Array
    constraints: Constraints | None
    n_constraints: int
    feas_tol: float

    def violation(self, x: Array) -> float:
        """Largest bound or constraint violation at x (<= 0 when feasible), scalar."""
        v = float(max(np.max(self.lower - x), np.max(x - self.upper)))
        if self.constraints is not None:
            c, _ = self.constraints(x)
            v = max(v, float(np.max(np.asarray(c, dtype=float))))
        return v

    def feasible(self, x: Array) -> bool:
        v = self.violation(x)
        return math.isfinite(v) and v <= self.feas_tol


class _Best:
    """Best feasible point seen so far, in minimisation sign."""

    def __init__(self) -> None:
        self.x: Array | None = None
        self.f = math.inf

    def offer(self, x: Array, f: float) -> None:
        if f < self.f:
            self.x, self.f = np.array(x, dtype=float), f



#: Ways a local nlopt run can end early that still leave usable evaluations. nlopt ≥ 2.8 raises
#: ``nlopt.runtime_error`` (not a RuntimeError subclass) for a generic failure; older versions raise
#: RuntimeError.
_NLOPT_STOPS: tuple[type[BaseException], ...] = (nlopt.RoundoffLimited, nlopt.ForcedStop, RuntimeError,
                                                 *((nlopt.runtime_error,) if hasattr(nlopt, "runtime_error") else ()))

def _as_box(lower: Array, upper: Array) -> tuple[Array, Array]:
    lo = np.atleast_1d(np.asarray(lower, dtype=float))
    hi = np.atleast_1d(np.asarray(upper, dtype=float))
    if lo.ndim != 1 or lo.shape != hi.shape:
        raise ValueError(f"lower and upper must both have shape (D,), got {lo.shape} and {hi.shape}")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError("lower and upper must be finite (the optimiser samples start points in the box)")
    if np.any(lo > hi):
        i = int(np.argmax(lo > hi))
        raise ValueError(f"lower[{i}] = {lo[i]} exceeds upper[{i}] = {hi[i]}; swap or fix the bounds")
    return lo, hi


def _sample_starts(prob: _Problem, rng: np.random.Generator, n: int,
                   sampler: Sampler | None) -> tuple[Array, Array]:
    """Up to n feasible points by rejection sampling, and some infeasible ones as a fallback."""
    D = prob.lower.shape[0]
    feasible: list[Array] = []
    spare: list[Array] = []
    have = 0
    for _ in range(_SAMPLE_ROUNDS):
        if sampler is None:
            cand = rng.uniform(prob.lower, prob.upper, size=(n, D))
        else:
            cand = np.clip(sampler(rng, n), prob.lower, prob.upper)
        if prob.constraints is None and sampler is None:
            return cand, np.zeros((0, D))
        ok = np.array([prob.feasible(x) for x in cand], dtype=bool)
        feasible.append(cand[ok])
        if len(spare) < n:
            spare.append(cand[~ok])
        have += int(ok.sum())
        if have >= n:
            break
    return np.concatenate(feasible)[:n], np.concatenate(spare)[:n]


def _local_run(prob: _Problem, fun: Objective, x_start: Array, sign: float, method: str,
               max_evals: int, xtol_rel: float, best: _Best) -> int:
    """One NLOPT run from x_start; offers its best feasible evaluated point to ``best``. Returns #evals."""
    D = x_start.shape[0]
    opt = nlopt.opt(_METHODS[method], D)
    opt.set_lower_bounds(prob.lower)
    opt.set_upper_bounds(prob.upper)
    trace_f: list[float] = []
    trace_x: list[Array] = []
    errors: list[BaseException] = []

    def objective(x: Array, grad: Array) -> float:
        if not np.all(np.isfinite(x)):
            raise nlopt.ForcedStop  # SLSQP stepped to NaN; the run's best point so far is kept
        try:
            f, g = fun(x)
        except Exception as err:  # re-raised below: NLOPT would otherwise report a generic failure
            errors.append(err)
            raise nlopt.ForcedStop from err
        f = sign * float(f)
        if not math.isfinite(f):
            raise nlopt.ForcedStop
        trace_f.append(f)
        trace_x.append(x.copy())
        if grad.size > 0:
            g = sign * np.asarray(g, dtype=float)
            if not np.all(np.isfinite(g)):
                raise nlopt.ForcedStop  # a non-finite gradient would send the next step to NaN
            grad[:] = g
        return f

    opt.set_min_objective(objective)
    cons = prob.constraints
    if cons is not None:

        def constraint(result: Array, x: Array, grad: Array) -> None:
            try:
                c, dc = cons(x)
            except Exception as err:
                errors.append(err)
                raise nlopt.ForcedStop from err
            result[:] = c
            if grad.size > 0:
                grad[:] = dc

        opt.add_inequality_mconstraint(constraint, np.full(prob.n_constraints, _NLOPT_CTOL))
    opt.set_maxeval(int(max_evals))
    opt.set_xtol_rel(float(xtol_rel))
    try:
        opt.optimize(np.clip(x_start, prob.lower, prob.upper))
    except _NLOPT_STOPS:
        pass  # keep whatever this run evaluated
    if errors:
        raise errors[0]
    for i in np.argsort(trace_f, kind="stable"):
        if trace_f[i] >= best.f:
            break
        if prob.constraints is None or prob.feasible(trace_x[i]):
            best.offer(trace_x[i], trace_f[i])
            break
    return len(trace_f)


def _pick_starts(pool: Array, values: Array, starts: int, rng: np.random.Generator) -> Array:
    """The best ⌈starts/2⌉ of the pool by value, the rest drawn at random from the remainder."""
    order = np.argsort(values, kind="stable")
    order = order[np.isfinite(values[order])]
    n_top = min(len(order), (starts + 1) // 2)
    top, rest = order[:n_top], order[n_top:]
    n_rest = min(len(rest), starts - n_top)
    extra = rng.choice(rest, size=n_rest, replace=False) if n_rest > 0 else rest[:0]
    return pool[np.concatenate([top, extra])]


def _optimize(fun: Objective, lower: Array, upper: Array, *, constraints: Constraints | None,
              n_constraints: int, starts: int, rng: np.random.Generator, x0: Array | None,
              batch_fun: Callable[[Array], Array] | None, maximize: bool, method: str, max_evals: int,
              xtol_rel: float, n_candidates: int | None, feas_tol: float,
              sampler: Sampler | None) -> OptResult:
    if method not in _METHODS:
        raise ValueError(f"method must be one of {sorted(_METHODS)}, got {method!r}")
    if starts < 1:
        raise ValueError(f"starts must be at least 1, got {starts}")
    if max_evals < 1:
        raise ValueError(f"max_evals must be at least 1, got {max_evals}")
    D = lower.shape[0]
    if constraints is not None and n_constraints <= 0:
        n_constraints = int(np.size(constraints(0.5 * (lower + upper))[0]))
    prob = _Problem(lower, upper, constraints if n_constraints > 0 else None, n_constraints, feas_tol)
    sign = -1.0 if maximize else 1.0

    given = np.zeros((0, D))
    if x0 is not None:
        given = np.atleast_2d(np.asarray(x0, dtype=float))
        if given.ndim != 2 or given.shape[1] != D:
            raise ValueError(f"x0 must have shape (k, {D}), got {np.shape(x0)}")
        given = np.clip(given[np.all(np.isfinite(given), axis=1)], lower, upper)  # projected onto the box
        if prob.constraints is not None:
            given = given[[prob.feasible(x) for x in given]]  # constraint-violating starts are skipped

    best = _Best()
    n_screened = 0
    if batch_fun is not None:
        n_pool = n_candidates if n_candidates is not None else max(20 * starts, 200)
        random_pts, spare = _sample_starts(prob, rng, n_pool, sampler)
        pool = np.concatenate([given, random_pts])
        chosen = pool[:0]
        if len(pool):
            values = sign * np.asarray(batch_fun(pool), dtype=float).reshape(-1)
            n_screened = len(pool)
            chosen = _pick_starts(pool, values, starts, rng)
            i = int(np.argmin(np.where(np.isfinite(values), values, np.inf)))
            if math.isfinite(values[i]):
                best.offer(pool[i], float(values[i]))
    else:
        n_random = n_candidates if n_candidates is not None else starts
        random_pts, spare = _sample_starts(prob, rng, n_random, sampler)
        chosen = np.concatenate([given, random_pts])
    if len(chosen) < starts:
        # Too few feasible starts: local runs from infeasible ones may still reach the feasible set.
        chosen = np.concatenate([chosen, spare[: starts - len(chosen)]])

    n_evals = 0
    for x_start in chosen:
        n_evals += _local_run(prob, fun, x_start, sign, method, max_evals, xtol_rel, best)
    if best.x is None:
        raise NoFeasiblePoint(
            f"no point satisfying the bounds and the {prob.n_constraints} constraint(s) was found from "
            f"{len(chosen)} starts; check that the constraints c(x) <= 0 admit a point inside the box")
    return OptResult(best.x, sign * best.f, n_evals, len(chosen), True, n_screened)


def optimize(fun: Objective, lower: Array, upper: Array, *,
             constraints: Constraints | None = None, n_constraints: int = 0,
             starts: int = 25, rng: np.random.Generator, x0: Array | None = None,
             batch_fun: Callable[[Array], Array] | None = None, maximize: bool = False,
             method: str = "slsqp", max_evals: int = 100, xtol_rel: float = 1e-6,
             n_candidates: int | None = None, feas_tol: float = 1e-8,
             center: Array | None = None, radius: ArrayLike | None = None) -> OptResult:
    """Multi-start local optimisation of ``fun`` over a box with inequality constraints c(x) <= 0.

    Start points: uniform in the box, rejection-sampled to satisfy the constraints, plus the rows
    of ``x0`` (projected onto the box; non-finite rows and rows violating the constraints are
    skipped).
    * With ``batch_fun``: a pool of ``x0`` and ``n_candidates`` (default max(20·starts, 200))
      feasible random points is valued in one call; the best ⌈starts/2⌉ and ⌊starts/2⌋ others drawn
      at random from the rest (against all starts falling in one basin) start the local runs.
    * Without: every feasible ``x0`` row plus ``starts`` random points (``n_candidates`` overrides
      that number) start local runs.
    Each local run is NLOPT SLSQP or MMA with the analytic gradient, at most ``max_evals``
    evaluations and relative x-tolerance ``xtol_rel``.

    Args:
        fun: x (D,) -> (value, gradient (D,)).
        lower, upper: box bounds, shape (D,), finite.
        constraints: x (D,) -> (c (m,), dc/dx (m, D)); feasible iff c <= 0 (thesis 3.8-3.9 style).
        n_constraints: m (inferred from one call when 0 and ``constraints`` is given).
        starts: number of random starts (thesis: 25 for VBO, 40 in chapter 3).
        rng: the only source of randomness.
        x0: extra start points (k, D), e.g. the data or the previous optimum.
        batch_fun: vectorised value (M, D) -> (M,) for screening candidates (same function as fun).
        maximize: maximise instead of minimise (``OptResult.f`` keeps the caller's sign).
        method: "slsqp" or "mma".
        max_evals, xtol_rel: per-run stopping rules.
        n_candidates: pool size (see above).
        feas_tol: accepted constraint violation, absolute, for returned points.
        center, radius: restrict the search to the box ``center ± radius`` ∩ [lower, upper]
            (radius scalar or (D,)): the L∞ neighbourhood of Alg. 4. See `minimize_local` for a
            Euclidean ball.

    Returns:
        `OptResult` with the best feasible point found.

    Raises:
        NoFeasiblePoint: (a ValueError) if no feasible point was found at all.
    """
    lo, hi = _as_box(lower, upper)
    if center is not None or radius is not None:
        lo, hi = _neighbourhood_box(lo, hi, center, radius)
    return _optimize(fun, lo, hi, constraints=constraints, n_constraints=n_constraints, starts=starts,
                     rng=rng, x0=x0, batch_fun=batch_fun, maximize=maximize, method=method,
                     max_evals=max_evals, xtol_rel=xtol_rel, n_candidates=n_candidates,
                     feas_tol=feas_tol, sampler=None)


def quasi_random(rng: np.random.Generator, n: int, dim: int) -> Array:
    """n points of the randomly shifted R_d lattice in [0, 1)^dim, shape (n, dim).

    x_k = frac(s + k·α), k = 1..n, α_j = φ_d^-(j+1) with φ_d the positive root of x^(d+1) = x + 1
    and the shift s ~ U[0, 1)^d from ``rng`` (Roberts 2018, "The unreasonable effectiveness of
    quasirandom sequences"): low discrepancy for every n, like a scrambled Sobol set, without
    importing scipy.stats (0.3-0.7 s, which every `varisk run` would pay at start-up).
    """
    phi = 2.0
    for _ in range(60):  # Newton on x^(d+1) − x − 1, from above: converges to φ_d monotonically
        phi -= (phi ** (dim + 1) - phi - 1.0) / ((dim + 1) * phi**dim - 1.0)
    alpha = phi ** -np.arange(1, dim + 1, dtype=float)
    k = np.arange(1, n + 1, dtype=float)[:, None]
    return np.mod(rng.uniform(size=dim) + k * alpha, 1.0)


def _distinct_best(pool: Array, values: Array, starts: int, min_dist: float) -> Array:
    """Indices of up to ``starts`` best finite values, each ≥ ``min_dist`` from those before it."""
    order = np.argsort(values, kind="stable")
    order = order[np.isfinite(values[order])]
    chosen: list[int] = []
    for i in order:
        if all(np.linalg.norm(pool[i] - pool[j]) >= min_dist for j in chosen):
            chosen.append(int(i))
            if len(chosen) == starts:
                break
    return np.asarray(chosen, dtype=int)


def optimize_screened(fun: Objective, batch_fun: Callable[[Array], Array], lower: Array, upper: Array, *,
                      rng: np.random.Generator, constraints: Constraints | None = None,
                      n_constraints: int = 0, raw_samples: int = 512, starts: int = 4,
                      x0: Array | None = None, near: int = 4, near_scale: float = 0.05,
                      sampler: Sampler | None = None, maximize: bool = False, method: str = "slsqp",
                      max_evals: int = 100, xtol_rel: float = 1e-6, feas_tol: float = 1e-8) -> OptResult:
    """Screen many candidates in one vectorised call, then run local optimisations from the best few.

    The criterion searches of BO/VBO and offline selection (BoTorch's raw-samples scheme):
    1. a pool of ``raw_samples`` quasi-random points (`quasi_random`, scaled to the box; or
       ``sampler(rng, raw_samples)``, clipped to the box) and the rows of ``x0`` (e.g. the data),
       kept where feasible, valued by one ``batch_fun`` call;
    2. ``raw_samples // 8`` points drawn N(x_i, (near_scale·(upper − lower))²) around each of the
       ``near`` best pool points (clipped to the box, kept where feasible), valued by one more
       call: the incumbent's basin is sampled densely, which a uniform pool is not;
    3. local NLOPT runs (``method``, analytic gradient, ``max_evals``, ``xtol_rel``) from the
       ``starts`` best points of both, each at least 10 % of the box diagonal from the ones before
       (starts in one basin find one optimum several times: on 120 EI/CB searches of VHGP fits to
       200 points in 2-D and 4-D, 1 % missed the best optimum in 17, 10 % in none).
    The best valued point is itself a candidate, so the result is never worse than the pool's best.
    Against `optimize`'s 25 starts (the thesis' multi-start) it takes 1/4 to 1/2 of the CPU time
    (`experiments/bench_search.py`) and finds the optimum at least as well against dense grids
    (`tests/test_criterion_search.py`).

    Args:
        fun: x (D,) -> (value, gradient (D,)). batch_fun: X (M, D) -> values (M,), the same function.
        lower, upper: box, shape (D,), finite. constraints, n_constraints: c(x) <= 0 as `optimize`.
        raw_samples: size of the quasi-random pool (≥ 1). starts: local runs (≥ 1).
        x0: extra candidates (k, D), projected onto the box; infeasible rows are skipped.
        near: pool points whose neighbourhoods are sampled; near_scale: that spread, a fraction of
            the box's side (0 skips step 2).
        sampler: (rng, n) -> (n, D) instead of the lattice (e.g. uniform in Alg. 4's ball).
        maximize, method, feas_tol: as `optimize`.

    Returns:
        `OptResult` (``n_screened``: points valued by ``batch_fun``).

    Raises:
        NoFeasiblePoint: no feasible pool point and no local run reached the feasible set.
    """
    if method not in _METHODS:
        raise ValueError(f"method must be one of {sorted(_METHODS)}, got {method!r}")
    if starts < 1 or raw_samples < 1:
        raise ValueError(f"starts and raw_samples must be at least 1, got {starts} and {raw_samples}")
    lo, hi = _as_box(lower, upper)
    D = lo.shape[0]
    if constraints is not None and n_constraints <= 0:
        n_constraints = int(np.size(constraints(0.5 * (lo + hi))[0]))
    prob = _Problem(lo, hi, constraints if n_constraints > 0 else None, n_constraints, feas_tol)
    sign = -1.0 if maximize else 1.0
    span = hi - lo

    def feasible_rows(P: Array) -> Array:
        P = np.clip(P[np.all(np.isfinite(P), axis=1)], lo, hi)
        if prob.constraints is None:
            return P
        return P[np.array([prob.feasible(x) for x in P], dtype=bool)] if len(P) else P

    if sampler is None:
        raw = lo + span * quasi_random(rng, raw_samples, D)
        # An extrapolating model's spread, and with it EI and CB at κ < 0, peaks on the box's faces
        # and vertices, which interior samples never reach: a quarter of the pool is snapped there.
        snap = rng.random((raw_samples // 4, D)) < 0.5
        faces = raw[: raw_samples // 4]
        raw = np.concatenate([raw, np.where(snap, np.where(faces - lo < hi - faces, lo, hi), faces)])
    else:
        raw = np.asarray(sampler(rng, raw_samples), dtype=float)
    infeasible_raw = np.clip(raw, lo, hi)
    given = np.zeros((0, D)) if x0 is None else np.atleast_2d(np.asarray(x0, dtype=float))
    if given.shape[1] != D:
        raise ValueError(f"x0 must have shape (k, {D}), got {given.shape}")
    pool = feasible_rows(np.concatenate([given, raw]))
    values = sign * np.asarray(batch_fun(pool), dtype=float).reshape(-1) if len(pool) else np.zeros(0)
    if len(pool) and near > 0 and near_scale > 0:
        centres = pool[_distinct_best(pool, values, near, 0.01 * float(np.linalg.norm(span)))]
        per = max(1, raw_samples // 8)
        extra = feasible_rows((centres[:, None, :] + near_scale * span
                               * rng.standard_normal((len(centres), per, D))).reshape(-1, D))
        if len(extra):
            pool = np.concatenate([pool, extra])
            values = np.concatenate([values, sign * np.asarray(batch_fun(extra), dtype=float).reshape(-1)])
    best = _Best()
    chosen = _distinct_best(pool, values, starts, 0.1 * float(np.linalg.norm(span)))
    if len(chosen):
        best.offer(pool[chosen[0]], float(values[chosen[0]]))
    x_starts = pool[chosen]
    if len(x_starts) < starts:
        # nothing (or too little) feasible was sampled: local runs may still reach the feasible set
        x_starts = np.concatenate([x_starts, infeasible_raw[: starts - len(x_starts)]])
    n_evals = sum(_local_run(prob, fun, x, sign, method, max_evals, xtol_rel, best) for x in x_starts)
    if best.x is None:
        raise NoFeasiblePoint(
            f"no point satisfying the bounds and the {prob.n_constraints} constraint(s) was found among "
            f"{raw_samples} samples and {len(x_starts)} local runs; check that c(x) <= 0 admits a point in the box")
    return OptResult(best.x, sign * best.f, n_evals, len(x_starts), True, len(pool))


def _neighbourhood_box(lo: Array, hi: Array, center: Array | None,
                       radius: ArrayLike | None) -> tuple[Array, Array]:
    if center is None or radius is None:
        raise ValueError("center and radius must be given together")
    c = np.asarray(center, dtype=float).reshape(-1)
    r = np.broadcast_to(np.asarray(radius, dtype=float), lo.shape)
    if c.shape != lo.shape:
        raise ValueError(f"center must have shape {lo.shape}, got {c.shape}")
    if np.any(r <= 0) or not np.all(np.isfinite(r)):
        raise ValueError(f"radius must be positive and finite, got {radius!r}")
    new_lo, new_hi = np.maximum(lo, c - r), np.minimum(hi, c + r)
    if np.any(new_lo > new_hi):
        raise ValueError("the neighbourhood center ± radius does not meet the box; move the center inside")
    return new_lo, new_hi


def minimize_local(fun: Objective, center: Array, lower: Array, upper: Array, radius: float | Array, *,
                   norm: str = "l2", constraints: Constraints | None = None, n_constraints: int = 0,
                   starts: int = 5, rng: np.random.Generator,
                   batch_fun: Callable[[Array], Array] | None = None, maximize: bool = False,
                   method: str = "slsqp", max_evals: int = 100, xtol_rel: float = 1e-6,
                   feas_tol: float = 1e-8) -> OptResult:
    """Optimise within a neighbourhood of ``center`` (Alg. 4: local offline policy selection).

    The feasible set is [lower, upper] ∩ the neighbourhood ∩ {c(x) <= 0}. ``norm="l2"``: the
    ellipsoid Σ_d ((x_d − center_d)/radius_d)² <= 1 (a ball of radius ε for a scalar radius),
    added as one more smooth inequality constraint; ``norm="inf"``: the box center ± radius.
    Starts are ``center`` (when feasible) and ``starts`` points uniform in the neighbourhood
    (screened by ``batch_fun`` when given, as in `optimize`). Give ``center`` and ``radius`` in the
    same (e.g. unit-scaled) coordinates as ``fun``.

    Args:
        center: shape (D,). radius: ε, scalar or (D,), > 0. Others as `optimize`.

    Returns:
        `OptResult`. Raises `NoFeasiblePoint` when nothing feasible is found.
    """
    lo, hi = _as_box(lower, upper)
    c = np.asarray(center, dtype=float).reshape(-1)
    lo, hi = _neighbourhood_box(lo, hi, c, radius)
    r = np.broadcast_to(np.asarray(radius, dtype=float), c.shape).copy()
    D = c.shape[0]
    if norm == "inf":
        return _optimize(fun, lo, hi, constraints=constraints, n_constraints=n_constraints, starts=starts,
                         rng=rng, x0=c[None, :], batch_fun=batch_fun, maximize=maximize, method=method,
                         max_evals=max_evals, xtol_rel=xtol_rel, n_candidates=None, feas_tol=feas_tol,
                         sampler=None)
    if norm != "l2":
        raise ValueError(f"norm must be 'l2' or 'inf', got {norm!r}")
    if constraints is not None and n_constraints <= 0:
        n_constraints = int(np.size(constraints(c)[0]))
    inner = constraints if n_constraints > 0 else None

    def ball_and_constraints(x: Array) -> tuple[Array, Array]:
        z = (x - c) / r
        ball = np.array([z @ z - 1.0])
        dball = (2.0 * z / r)[None, :]
        if inner is None:
            return ball, dball
        ci, dci = inner(x)
        return (np.concatenate([ball, np.asarray(ci, dtype=float).reshape(-1)]),
                np.vstack([dball, np.asarray(dci, dtype=float).reshape(-1, D)]))

    def in_ball(gen: np.random.Generator, n: int) -> Array:
        direction = gen.standard_normal((n, D))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        return c + r * direction * gen.uniform(size=(n, 1)) ** (1.0 / D)

    return _optimize(fun, lo, hi, constraints=ball_and_constraints, n_constraints=n_constraints + 1,
                     starts=starts, rng=rng, x0=c[None, :], batch_fun=batch_fun, maximize=maximize,
                     method=method, max_evals=max_evals, xtol_rel=xtol_rel, n_candidates=None,
                     feas_tol=feas_tol, sampler=in_ball)


def minimize_box(fun: Objective, x0: Array, lower: Array, upper: Array, *, method: str = "mma",
                 max_evals: int = 200, ftol_rel: float = 1e-6) -> tuple[Array, float, int]:
    """One local nlopt minimisation (MMA or SLSQP, analytic gradients) of fun(x) -> (f, df/dx)
    within the box [lower, upper], from x0 (clipped in); no multi-start, no constraints.

    This is the nlopt path of the models' hyperparameter fits (`varisk_cli.models._numerics`).
    A non-finite value or gradient, or an exception from ``fun`` (e.g. a failed Cholesky far from
    the optimum), ends the solve; the best point seen is kept.

    Returns:
        (best x (n,), its f, evaluations used); f is inf when no evaluation succeeded.
    """
    if method not in _METHODS:
        raise ValueError(f"method must be one of {sorted(_METHODS)}, got {method!r}")
    lo, hi = _as_box(lower, upper)
    x_start = np.clip(np.asarray(x0, dtype=float), lo, hi)
    best_x, best_f, n = x_start.copy(), math.inf, 0
    opt = nlopt.opt(_METHODS[method], x_start.size)
    opt.set_lower_bounds(lo)
    opt.set_upper_bounds(hi)

    def objective(x: Array, grad: Array) -> float:
        nonlocal best_x, best_f, n
        if not np.all(np.isfinite(x)):
            raise nlopt.ForcedStop
        n += 1
        try:
            f, g = fun(x)
        except (np.linalg.LinAlgError, ValueError, FloatingPointError):
            raise nlopt.ForcedStop from None
        g = np.asarray(g, dtype=float)
        if not (math.isfinite(float(f)) and np.all(np.isfinite(g))):
            raise nlopt.ForcedStop
        if f < best_f:
            best_x, best_f = x.copy(), float(f)
        if grad.size > 0:
            grad[:] = g
        return float(f)

    opt.set_min_objective(objective)
    opt.set_maxeval(int(max_evals))
    opt.set_ftol_rel(float(ftol_rel))
    try:
        opt.optimize(x_start)
    except _NLOPT_STOPS:
        pass
    return best_x, best_f, n
