"""An independent 3-D simulation of a sphere rolling on an atlas surface, no Montana equations.

The pattern of :mod:`tests.kinematics.reference_closed` (sphere centre ``c`` and rotation
``Q`` as a rigid body, contact by closest-point projection of ``c``), for a surface known
only through its charts' embeddings ``X(a, b)`` (e.g. a fitted object's atlas): the contact
is the point minimising ``|c - X(a, b)|``, found here by Newton's method on the gradient of
``|X - c|^2 / 2`` with its exact Hessian (the charts' first and second derivatives), in
every chart whose trusted region holds the solution, warm-started from the last solution
in that chart. Where several charts hold it (their overlap), the one with the largest
margin is used; the charts must agree there (the point of the blended caps), so which one
does not matter. The rolling model's frames, rates and switching logic are not used.

Inputs are in world coordinates: the sphere spins at ``w_sph = -omega``, its centre moves
at ``c_dot = R_s w_sph x n`` (``n = (c - p) / |c - p|``) and ``Q_dot = [w_sph]_x Q``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import DOP853, solve_ivp

ITERATIONS = 50
TOL = 1e-14  # chart coordinates (radians or tan): ~1e-16 m on these objects


@dataclass
class AtlasProjector:
    """Closest-point projection onto the union of an atlas's trusted regions.

    :param charts: objects with ``embedding_derivatives(a, b)`` and ``margin(a, b)``.
    :param guesses: per chart, the last solution's ``(a, b)`` (set by :meth:`seed`).
    """

    charts: tuple
    guesses: dict[int, tuple[float, float]] = field(default_factory=dict)
    current: int = -1
    last: np.ndarray | None = None

    def _newton(self, k: int, c: np.ndarray, a: float, b: float) -> tuple[float, float] | None:
        """Newton on ``grad |X(a, b) - c|^2 / 2 = 0`` from ``(a, b)``; a step that leaves the
        chart's domain (non-finite ``X``) or increases the distance is halved until it does
        not (None if it cannot). The distance check keeps a guess from a far contact (e.g.
        after a rejected solver step) from jumping off where ``I + R_s K`` is nearly
        singular (a concave groove about as curved as the sphere, the carrot's thick end);
        near the solution the full step decreases the distance, so it is plain Newton."""
        chart = self.charts[k]
        jet = chart.embedding_derivatives(a, b)
        for _ in range(ITERATIONS):
            d = jet.x - c
            g = np.array([d @ jet.x_u, d @ jet.x_v])
            h = np.array(
                [
                    [jet.x_u @ jet.x_u + d @ jet.x_uu, jet.x_u @ jet.x_v + d @ jet.x_uv],
                    [jet.x_u @ jet.x_v + d @ jet.x_uv, jet.x_v @ jet.x_v + d @ jet.x_vv],
                ]
            )
            try:
                step = -np.linalg.solve(h, g)
            except np.linalg.LinAlgError:
                return None
            if not np.all(np.isfinite(step)):
                return None
            distance = float(d @ d)
            for _ in range(30):
                trial = chart.embedding_derivatives(a + float(step[0]), b + float(step[1]))
                if np.all(np.isfinite(trial.x)) and np.all(np.isfinite(trial.x_vv)):
                    moved = trial.x - c
                    # rounding of |d|^2 near the solution: 1e-12 of it, far below any step
                    if float(moved @ moved) <= distance * (1.0 + 1e-12):
                        break
                step = 0.5 * step
            else:
                return None
            a, b, jet = a + float(step[0]), b + float(step[1]), trial
            if np.abs(step).max() < TOL:
                break
        return a, b

    def seed(self, k: int, a: float, b: float) -> None:
        """Start chart ``k``'s Newton from ``(a, b)``."""
        self.guesses[k] = (float(a), float(b))

    def project(self, c: np.ndarray) -> tuple[np.ndarray, int]:
        """The closest surface point to ``c`` (3,) and the chart it was found in.

        The chart of the last projection is tried first and kept while the solution lies
        in its trusted region; otherwise every seeded chart is tried and the one with the
        largest margin is taken.
        """
        if self.current in self.guesses:
            found = self._newton(self.current, c, *self.guesses[self.current])
            if found is not None and float(self.charts[self.current].margin(*found)) > 0.0:
                self.guesses[self.current] = found
                self.last = self.charts[self.current].embedding_derivatives(*found).x
                return self.last, self.current
        if self.last is not None:  # restart the other charts from the last contact
            for k, chart in enumerate(self.charts):  # the current one too: it may be stale
                a, b = chart.inverse(self.last)
                if np.isfinite(a) and np.isfinite(b):
                    self.guesses[k] = (float(a), float(b))
        best, best_margin, best_k = None, -np.inf, -1
        tried = []
        for k, guess in list(self.guesses.items()):
            found = self._newton(k, c, *guess)
            tried.append((k, guess, found))
            if found is None:
                continue
            margin = float(self.charts[k].margin(*found))
            tried[-1] = (k, guess, found, margin)
            if np.isfinite(margin) and margin > -1e-3:
                self.guesses[k] = found  # keep tracking it while it is near its region
            if margin > best_margin:
                best, best_margin, best_k = found, margin, k
        assert best is not None and best_margin > 0.0, f"no chart holds the contact {c}: {tried}"
        self.current = best_k
        point = self.charts[best_k].embedding_derivatives(*best).x
        self.last = point
        return point, best_k

    def seed_all(self, point: np.ndarray, inverses) -> None:
        """Seed every chart from its inverse of a surface point (``inverses[k](p)``)."""
        for k, inverse in enumerate(inverses):
            a, b = inverse(point)
            if np.isfinite(a) and np.isfinite(b):
                self.seed(k, float(a), float(b))


def _hat(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


@dataclass
class AtlasReference:
    contact: np.ndarray  # (N, 3) m
    rotation: np.ndarray  # (N, 3, 3) body -> world
    chart: np.ndarray  # (N,) the chart each contact was found in
    gap: float  # max | |c - p| - R_s | (m)
    failure: str | None = None  # why it stopped before the last sample (``partial``)


def simulate(
    projector: AtlasProjector,
    contact0: np.ndarray,
    normal0: np.ndarray,
    rotation0: np.ndarray,
    sphere_radius: float,
    t_eval: np.ndarray,
    omega,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    slip=None,
    max_step: float = np.inf,
    partial: bool = False,
) -> AtlasReference:
    """Roll from ``contact0`` (normal ``normal0``), sphere at ``rotation0``; world ``omega``
    (3,) or a callable of ``t``; sampled at ``t_eval``. Warm starts carry from one call to
    the next. ``slip`` (None, (3,) or a callable of ``t``): the object's contact-point
    velocity relative to the sphere's (world, its normal part dropped; the atlas roller's
    ``frame="world"`` input), so the sphere's contact point moves at ``-slip`` and its
    centre at ``R_s w_sph x n - slip`` (as tests/kinematics/reference_closed.py).
    ``max_step`` (s) bounds the solver's steps, so that no trial stage puts the centre so far
    from the last contact that the projection's warm starts miss it. ``partial``: where
    the projection finds no chart (e.g. the sphere meets the surface elsewhere, or the
    distance has no local minimum near the contact: a groove more curved than the
    sphere), stop and return the samples so far with ``failure`` set, instead of raising."""

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        w_sphere = -np.asarray(omega(t) if callable(omega) else omega, dtype=float)
        c = y[:3]
        n = c - projector.project(c)[0]
        n /= np.linalg.norm(n)
        c_dot = sphere_radius * np.cross(w_sphere, n)
        if slip is not None:
            s = np.asarray(slip(t) if callable(slip) else slip, dtype=float)
            c_dot = c_dot - (s - (s @ n) * n)
        return np.concatenate([c_dot, (_hat(w_sphere) @ y[3:].reshape(3, 3)).ravel()])

    y0 = np.concatenate([contact0 + sphere_radius * normal0, np.asarray(rotation0).ravel()])
    # the samples are projected afterwards in time order from the starting warm starts
    # (the projector's state at the end of the integration belongs to the last sample)
    sampler = copy.deepcopy(projector)
    failure = None
    if partial:  # step the solver by hand, keeping the samples up to a failure
        solver = DOP853(rhs, t_eval[0], y0, t_eval[-1], rtol=rtol, atol=atol, max_step=max_step)
        samples, i = [y0], 1
        while i < len(t_eval):
            try:
                message = solver.step()
            except AssertionError as error:
                failure = f"at {solver.t:.3f} s: {str(error).split(':')[0]}"
                break
            if solver.status == "failed":
                failure = f"at {solver.t:.3f} s: {message}"
                break
            dense = solver.dense_output()
            while i < len(t_eval) and t_eval[i] <= solver.t:
                samples.append(dense(t_eval[i]))
                i += 1
        states = np.array(samples)
    else:
        sol = solve_ivp(
            rhs, (t_eval[0], t_eval[-1]), y0, method="DOP853", t_eval=t_eval, rtol=rtol,
            atol=atol, max_step=max_step,
        )  # fmt: skip
        assert sol.success, sol.message
        states = sol.y.T
    contacts, charts, rotations, centres = [], [], [], []
    for i, y in enumerate(states):
        try:
            p, chart = sampler.project(y[:3])
        except AssertionError as error:
            if not partial:
                raise
            failure = f"at {t_eval[i]:.3f} s (sample): {str(error).split(':')[0]}"
            break
        contacts.append(p)
        charts.append(chart)
        rotations.append(y[3:].reshape(3, 3))
        centres.append(y[:3])
    contact = np.array(contacts)
    gap = np.abs(np.linalg.norm(np.array(centres) - contact, axis=1) - sphere_radius).max()
    return AtlasReference(contact, np.array(rotations), np.array(charts), float(gap), failure)
