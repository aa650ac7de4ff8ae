"""Low-rank basis of the stacked Hankel data ``[H_u; H_x; 1']`` as the window slides.

:class:`HankelBasis` keeps the reduced form's basis and metric (see
:mod:`~kideepc_ros.core.problems`) from the Gram matrix of the data, updated per slide.
"""

from __future__ import annotations

import numpy as np

from . import metric_kernel
from .data import ColumnWindow, hankel


class HankelBasis:
    """Low-rank basis of the stacked data matrix ``D = [H_u; H_x; 1']``, kept as T slides.

    Column j of D stacks ``inputs[j : j + u_depth]``, ``states[j : j + x_depth, x_columns]``
    (both sample-major, as :func:`hankel`) and a 1 (the affine row of (3f)); D has
    ``T - max(u_depth, x_depth) + 1`` columns. Only its Gram matrix ``G = D D'`` (rows x
    rows) is stored, never D. When the window slides by one sample, G gains the new last
    column's outer product and loses the dropped first column's: O(rows^2) whatever T
    (applied lazily, in one matrix product when G is next needed).

    The basis ``B`` (rows x rank, orthonormal) is the leading eigenvectors of ``G``,
    computed when it is first built and then after every ``refresh`` slides (an
    eigendecomposition, O(rows^3), gated by ``gap``; a slide marks it due and
    :meth:`refresh_now` runs it, so that a controller can do it after its tick's command);
    with ``track`` a subspace-iteration step follows G on every other slide. Between basis
    changes only the metric ``M = B' G B`` follows the data, as ``M^-1`` by two
    Sherman-Morrison updates a slide (O(rank^2)). With ``g = B z``::

        min ||alpha||^2  s.t.  B' D alpha = z    equals    z' M^-1 z,

    so ``z' M^-1 z`` is the exact min-norm ``||alpha||^2`` of the projected predictor for any
    orthonormal B, and the usual ``g' (D D')^+ g`` when B spans the range of D (here with a
    small ridge on M, see :data:`METRIC_RIDGE`).

    Args:
        u_depth: block rows of the input Hankel.
        x_depth: block rows of the state Hankel.
        x_columns: state components in the state Hankel.
        rank: r, the number of basis vectors.
        refresh: slides between eigendecompositions (0: only when first built).
        gap: a refresh replaces the basis only if ``lambda_r >= gap * lambda_{r+1}`` for
            the window's eigenvalues: the data must show a clear rank-r behaviour. Noisy,
            weakly exciting closed-loop data (a smooth tracking input) does not, and its
            leading eigenvectors would mix noise into the basis; the basis learnt from the
            persistently exciting collection is kept instead (0: always replace).
        track: on every other slide, one subspace-iteration step (:meth:`_track`) so that
            the basis follows a moving subspace (DeePC: the pose rows drift with the robot).
        regressor_rows: with them (rank of them), the basis is the graph of the least-
            squares predictor of the other rows from these (:meth:`_set_regression_basis`)
            instead of the leading eigenvectors; the gap test of ``gap`` still applies.
        pinned_rows: rows of g fixed by equality constraints (k of them). The basis is then
            rotated within its span so that only its first k columns have nonzeros there:
            the equalities fix ``z[:k]`` and leave ``z[k:]`` free (a cheap null space).
        causal_mask: with ``regressor_rows``, bool (predicted rows, regressor rows): the
            regressors each predicted row may use (:meth:`_causal_fit`); None: all.
    """

    _MAX_PENDING = 128

    def __init__(self, u_depth: int, x_depth: int, x_columns: np.ndarray, rank: int,
                 refresh: int, gap: float = 0.0, track: bool = False,
                 pinned_rows: np.ndarray | None = None,
                 regressor_rows: np.ndarray | None = None,
                 causal_mask: np.ndarray | None = None) -> None:
        self.pinned_rows = None if pinned_rows is None else np.asarray(pinned_rows)
        self.regressor_rows = None if regressor_rows is None else np.asarray(regressor_rows)
        if self.regressor_rows is not None and self.regressor_rows.size != rank:
            raise ValueError(f"{self.regressor_rows.size} regressor rows for rank {rank}")
        self.u_depth, self.x_depth = u_depth, x_depth
        self.x_columns = np.asarray(x_columns)
        # A slice where the components are consecutive: a view, not a fancy-index copy.
        self._x_select = (slice(int(self.x_columns[0]), int(self.x_columns[-1]) + 1)
                          if np.array_equal(self.x_columns,
                                            np.arange(self.x_columns[0], self.x_columns[-1] + 1))
                          else self.x_columns)
        self.rank, self.refresh, self.gap, self.track = rank, refresh, gap, track
        self.last_gap = float("nan")
        """``lambda_r / lambda_{r+1}`` at the last gated refresh."""
        self.rows: int | None = None
        self.basis: np.ndarray | None = None
        self.metric_inverse: np.ndarray | None = None
        self.eigenvalues: np.ndarray | None = None
        self.version = 0
        """Incremented whenever ``basis`` changes."""
        self.rebuilds = 0
        self.metric_resets = 0
        self._ridge = self.METRIC_RIDGE  # set with the basis (see METRIC_RIDGE)
        self._gram: np.ndarray | None = None
        self._pending: list[tuple[np.ndarray, ...]] = []
        self._count: int | None = None
        self._first: np.ndarray | None = None
        self._since_refresh = 0
        self.refresh_due = False
        """A gated refresh is due (``refresh`` slides since the last): :meth:`refresh_now`."""
        self._phi: np.ndarray | None = None
        self._ridge_rr = 0.0
        self.min_rank = rank
        """Fewest basis directions the regression keeps (the order estimate's floor)."""
        self.kept = rank
        """Basis directions kept: ``m L + n + 1`` with the order n estimated from the data."""
        self.active_rank = rank
        """Leading columns of :attr:`basis` that may be nonzero; the others are zero (the
        directions the regression did not keep), so a solver may drop them: their
        coordinates of z change nothing and their metric pins them at zero."""
        self.residual_variance = float("nan")
        """Per-row residual variance of the regression at its last fit from data."""
        self.causal_mask = None if causal_mask is None else np.asarray(causal_mask, bool)
        """Bool (predicted rows, regressor rows): the regressors each predicted row may use
        (None: every one)."""
        self._causal_groups = [] if self.causal_mask is None else _row_groups(self.causal_mask)
        self._causal_order = _nested_order(self._causal_groups, rank)
        metric_kernel.warm_up()

    # ------------------------------------------------------------------------- data
    def column(self, inputs: np.ndarray, states: np.ndarray, j: int) -> np.ndarray:
        """Column j of D."""
        return np.concatenate([inputs[j:j + self.u_depth].ravel(),
                               states[j:j + self.x_depth][:, self.x_columns].ravel(), [1.0]])

    def matrix(self, inputs: np.ndarray, states: np.ndarray) -> np.ndarray:
        """The whole D (rows x columns), O(T); used on a rebuild and in tests."""
        columns = len(inputs) - max(self.u_depth, self.x_depth) + 1
        hu = hankel(inputs[: self.u_depth + columns - 1], self.u_depth)
        hx = hankel(states[: self.x_depth + columns - 1][:, self.x_columns], self.x_depth)
        return np.vstack([hu, hx, np.ones((1, columns))])

    def _materialise(self) -> None:
        if not self._pending:
            return
        new, old = (np.array(c).T for c in zip(*self._pending, strict=True))
        self._gram += new @ new.T - old @ old.T
        self._pending.clear()

    @property
    def gram(self) -> np.ndarray:
        """``G = D D'`` of the current window."""
        self._materialise()
        return self._gram

    # ----------------------------------------------------------------------- update
    def update(self, inputs: np.ndarray, states: np.ndarray, count: int | None,
               warm: np.ndarray | None = None) -> tuple[bool, np.ndarray | None]:
        """Follow a window of samples.

        Args:
            inputs, states: the data window (T, m) and (T, n), oldest first.
            count: pushes since the window was created
                (:attr:`~kideepc_ros.core.data.SlidingWindow.count`). One more than at the
                last call: incremental update; equal: nothing to do; otherwise (or None) D
                is rebuilt from the window, O(T).
            warm: a decision ``z`` of the previous data (or None).

        Returns:
            (the basis changed, ``warm`` carried over to the current data). After a slide
            it is the previous prediction ``g = B z`` one sample on (every block of samples
            moved up by one, its last held; the usual MPC shift), projected on the basis;
            after a basis change without a slide, ``B' B_old z``. (The full form's
            ``H_{t+1} alpha`` needed ``M^-1`` of directions the data hardly excites, whose
            rounding it amplified.)
        """
        if count is not None and count == self._count:
            return False, warm
        if count is not None and self._count is not None and count == self._count + 1:
            self._count = count
            columns = len(inputs) - max(self.u_depth, self.x_depth) + 1
            return self._slide(self.column(inputs, states, columns - 1),
                               self.column(inputs, states, 0), warm)
        self._count = count
        return self._rebuild_keeping(self.matrix(inputs, states), warm)

    def follow(self, window: ColumnWindow,
               warm: np.ndarray | None = None) -> tuple[bool, np.ndarray | None]:
        """Follow a :class:`ColumnWindow` (columns of on-grid trajectories) as
        :meth:`update` follows a window of samples: a new column is one slide."""
        if window.count == self._count:
            return False, warm
        if self._count is not None and window.count == self._count + 1:
            self._count = window.count
            return self._slide(self.stacked(window, -1), self.stacked(window, 0), warm)
        self._count = window.count
        return self._rebuild_keeping(self.stacked_matrix(window), warm)

    def stacked(self, window: ColumnWindow, j: int) -> np.ndarray:
        """Column j of D from a column window."""
        inputs, states = window.column(j)
        column = np.empty(inputs.size + self.x_depth * self.x_columns.size + 1)
        column[: inputs.size] = inputs
        column[inputs.size:-1].reshape(self.x_depth, -1)[:] = (
            states.reshape(window.depth, -1)[: self.x_depth, self._x_select])
        column[-1] = 1.0
        return column

    def stacked_matrix(self, window: ColumnWindow) -> np.ndarray:
        """The whole D from a column window (rows x C)."""
        n_state = window.states.shape[0] // window.depth
        columns = window.states.shape[1]
        states = window.states.reshape(window.depth, n_state, columns)[: self.x_depth]
        return np.vstack([window.inputs, states[:, self.x_columns, :].reshape(-1, columns),
                          np.ones((1, columns))])

    def _rebuild_keeping(self, d: np.ndarray,
                         warm: np.ndarray | None) -> tuple[bool, np.ndarray | None]:
        old = self.basis
        changed = self._rebuild(d)
        if warm is not None and changed and old is not None and old.shape == self.basis.shape:
            warm = self.basis.T @ (old @ warm)
        return changed, warm

    def _slide(self, new: np.ndarray, second: np.ndarray,
               warm: np.ndarray | None) -> tuple[bool, np.ndarray | None]:
        """D loses its first column and gains ``new``; ``second`` is its new first."""
        old = self._first
        self._first = second
        self._since_refresh += 1
        self.refresh_due = bool(self.refresh) and self._since_refresh >= self.refresh
        if self.track:
            # The warm start one sample on, in the rows of g (the basis changes below).
            shifted = None if warm is None else self._shifted(self.basis @ warm)
            self._pending.append((new, old))
            self._materialise()
            changed = self._track()
            return changed, None if shifted is None else self.basis.T @ shifted
        warm = None if warm is None else self._shift_map @ warm  # B' S B z
        self._pending.append((new, old))
        if len(self._pending) >= self._MAX_PENDING:
            self._materialise()
        # Woodbury for M + b_new b_new' - b_old b_old': one rank-2 update of M^-1 (compiled:
        # :mod:`~kideepc_ros.core.metric_kernel`).
        if not metric_kernel.woodbury_slide(self.metric_inverse, self.basis, new, old):
            self.metric_resets += 1  # rounding would lose definiteness: recompute
            self._recompute_metric()
        return False, warm

    def refresh_now(self, warm: np.ndarray | None = None) -> tuple[bool, np.ndarray | None]:
        """The gated refresh that came due at the last slide (:attr:`refresh_due`), if any:
        the gap test and, when it passes, a new basis; when it does not, the metric is
        recomputed from G (rounding of the Woodbury updates does not accumulate).

        A slide only marks it due: the caller runs it when it has time, e.g. a controller
        after the tick's command went out (the next tick solves with the new basis). It is
        the one piece of the tick that grows with the basis' rows cubed.

        Returns:
            (the basis changed, ``warm`` (a decision z of the old basis) in the new one:
            ``B' B_old z``).
        """
        if not self.refresh_due:
            return False, warm
        self.refresh_due = False
        self._materialise()
        old = self.basis
        if not self._diagonalise(gated=True):
            self._recompute_metric()
            return False, warm
        if warm is not None and old is not None and old.shape == self.basis.shape:
            warm = self.basis.T @ (old @ warm)
        return True, warm

    def _shifted(self, g: np.ndarray) -> np.ndarray:
        """The prediction ``g`` (rows of D; or a matrix of such columns) one sample later:
        every block of samples moves up by one, its last sample held; the affine 1 stays."""
        shifted = g.copy()
        n_x = self.x_columns.size
        n_u = (g.shape[0] - 1 - self.x_depth * n_x) // self.u_depth
        for start, depth, width in ((0, self.u_depth, n_u),
                                    (self.u_depth * n_u, self.x_depth, n_x)):
            block = shifted[start:start + depth * width]
            block[:-width] = g[start + width:start + depth * width]
        return shifted

    def _rebuild(self, d: np.ndarray) -> bool:
        self.rows = d.shape[0]
        self._gram = d @ d.T
        self._pending.clear()
        self._first = d[:, 0].copy()
        self.rebuilds += 1
        if self.basis is not None and self.basis.shape[0] == self.rows:
            # Keep the basis (a warm start expressed in it stays valid); only the metric
            # follows the data, as between refreshes.
            self._recompute_metric()
            return False
        self._diagonalise()
        return True

    # ------------------------------------------------------------------------ basis
    METRIC_RIDGE = 1e-8
    """``M`` is kept as ``B' G B + eps I`` with ``eps`` this times its largest eigenvalue at
    the last basis change. Noise-free closed-loop data leaves a direction of the basis
    unexcited (eigenvalues of ``B' G B`` down to 1e-14 of the largest, measured), whose
    eigenvectors the rounding decides: without the ridge the rank-2 downdates lost
    definiteness on 3 % of the slides, and a 1e-13 change of the data moved the inputs by
    up to 0.07. The ridge makes the penalty on those directions the same, ``lambda_alpha /
    eps``, whichever they are, and is the same matrix whether updated or recomputed. 1e-8
    (measured, with the shifted warm start: 1e-13 changes then move the inputs by at most
    3e-4 and the mean error by under 0.5 %); 1e-7 already let the 1.5 m/s circle chatter (a
    penalty too weak to keep out directions the data does not support)."""

    def _set_basis(self, basis: np.ndarray, eigenvalues: np.ndarray) -> None:
        self.eigenvalues = eigenvalues
        self._ridge = self.METRIC_RIDGE * max(float(eigenvalues[0]), 1.0)
        metric_inverse = np.diag(1.0 / (np.maximum(eigenvalues, 0.0) + self._ridge))
        active = self.kept if self.regressor_rows is not None else basis.shape[1]
        if self.pinned_rows is not None and self.pinned_rows.size:
            # Rotate within the span so that only the first k coordinates reach the pinned
            # rows: B[pinned] Q = [R', 0]. The span, and so the problem, is unchanged. Only
            # the active columns turn: the zero ones stay zero and last.
            q, _ = np.linalg.qr(basis[self.pinned_rows, :active].T, mode="complete")
            basis = basis.copy()
            basis[:, :active] = basis[:, :active] @ q
            metric_inverse[:active, :active] = q.T @ metric_inverse[:active, :active] @ q
        self.active_rank = active
        self.basis = np.ascontiguousarray(basis)
        # The warm start's shift in z between refreshes, B' S B (S: _shifted), one
        # (rank x rank) product a slide instead of two with B and the shift of g.
        self._shift_map = self.basis.T @ self._shifted(self.basis)
        self.metric_inverse = metric_inverse
        self.version += 1

    def _diagonalise(self, gated: bool = False) -> bool:
        """Take the leading eigenvectors of G as the basis; returns True if it did.

        ``gated``: keep the current basis unless G has a spectral gap at the rank,
        ``lambda_r >= gap * lambda_{r+1}`` (the window holds a clear rank-r behaviour).
        """
        self._since_refresh = 0
        if gated:
            # The eigenvalues alone for the gate (about 2.5x cheaper than with the vectors,
            # measured at 141 rows): most refreshes in tracking are refused.
            rank = self.kept if self.regressor_rows is not None else self.rank
            values = np.linalg.eigvalsh(self.gram)[::-1]
            below = values[rank] if values.size > rank else 0.0
            self.last_gap = values[rank - 1] / max(below, 1e-300)
            if self.last_gap < self.gap:
                return False
        if self.regressor_rows is not None:
            self._set_regression_basis(prior=gated)
            return True
        values, vectors = np.linalg.eigh(self.gram)
        order = np.argsort(values)[::-1][: self.rank]
        self._set_basis(vectors[:, order], values[order])
        return True

    @property
    def phi(self) -> np.ndarray | None:
        """The regression's map (predicted rows x regressor rows; predicted rows: those not
        in :attr:`regressor_rows`, in order), None before the first fit or without
        regressors."""
        return self._phi

    def _set_regression_basis(self, prior: bool = False) -> None:
        """The graph of the ridge least-squares predictor as the basis (``regressor_rows``).

        With R the regressor rows of g and X the others, the data's map is
        ``Phi = (G[X, R] + rho Phi_0) (G[R, R] + rho I)^-1`` (from the Gram matrix alone),
        ``rho`` the data's noise energy (:meth:`_noise_ridge`) and ``Phi_0`` the previous
        map on a gated refresh (``prior``; zero at the first fit): directions the window
        does not excite keep the old model. The graph ``{g : g[R] = r, g[X] = Phi r}`` is
        rotated to the eigenvectors of ``M = B' G B`` and only the directions with more
        energy than :data:`NOISE_MARGIN` times the noise are kept (at least
        :attr:`min_rank`): the order the data shows, fixed at the first fit (:attr:`kept`).
        """
        gram, rows = self.gram, self.regressor_rows
        others = np.setdiff1d(np.arange(self.rows), rows)
        g_rr = gram[np.ix_(rows, rows)]
        g_xr = gram[np.ix_(others, rows)]
        refit = not (prior and self._phi is not None)
        if refit or self.causal_mask is None:  # the causal refit needs no eigenvectors
            values, vectors = np.linalg.eigh(g_rr)
            values, vectors = values[::-1], vectors[:, ::-1]
            values = np.maximum(values, 0.0)
        if refit:
            self._ridge_rr = self._noise_ridge(gram, others, g_xr, values, vectors)
        rho = self._ridge_rr
        if self.causal_mask is not None:
            phi = self._causal_fit(g_rr, g_xr, rho, self._phi if prior else None)
        else:
            target = g_xr @ vectors
            if prior and self._phi is not None:
                target = target + rho * (self._phi @ vectors)
            phi = (target / (values + rho)) @ vectors.T
        self._phi = phi
        graph = np.zeros((self.rows, rows.size))
        graph[rows] = np.eye(rows.size)
        graph[others] = phi
        basis, _ = np.linalg.qr(graph)
        metric = basis.T @ gram @ basis
        values, vectors = np.linalg.eigh(metric)
        order = np.argsort(values)[::-1]
        values, basis = values[order], basis @ vectors[:, order]
        if not prior:  # the order: the directions the data excites above its noise
            noise = self.NOISE_MARGIN * float(gram[-1, -1]) * self.residual_variance
            self.kept = int(np.clip(np.sum(values > max(noise, 0.0)), self.min_rank,
                                    self.rank))
        basis[:, self.kept:] = 0.0
        values[self.kept:] = 0.0
        self._set_basis(basis, values)

    def _causal_fit(self, g_rr: np.ndarray, g_xr: np.ndarray, rho: float,
                    prior: np.ndarray | None) -> np.ndarray:
        """The ridge least-squares map with each predicted row regressed only on the
        regressors :attr:`causal_mask` allows it (a future velocity on the inputs before
        it): rows sharing a mask are solved together,
        ``(G[a, a] + rho I) phi_a' = G[a, x]' (+ rho phi_0,a')``, ``a`` the allowed
        regressors. The unconstrained fit gives future inputs weight on past outputs
        wherever the data is noisy or nonlinear; this one cannot (causal SPC: Sader et al.,
        "Causality-informed data-driven predictive control", 2023)."""
        phi = np.zeros_like(g_xr)
        order = self._causal_order
        if order is not None:
            # Nested sets (each step may use the inputs of the steps before it too): with the
            # regressors in order, every set is a leading block of the same matrix, whose
            # Cholesky factor is the leading block of one factor (one O(r^3) factorisation
            # instead of one LU per set).
            lhs = g_rr[np.ix_(order, order)] + rho * np.eye(order.size)
            factor = np.linalg.cholesky(lhs)
            for rows, allowed in self._causal_groups:
                ordered = order[: allowed.size]
                rhs = g_xr[np.ix_(rows, ordered)].T
                if prior is not None:
                    rhs = rhs + rho * prior[np.ix_(rows, ordered)].T
                phi[np.ix_(rows, ordered)] = metric_kernel.leading_cholesky_solve(
                    factor, allowed.size, np.ascontiguousarray(rhs)).T
            return phi
        for rows, allowed in self._causal_groups:
            lhs = g_rr[np.ix_(allowed, allowed)] + rho * np.eye(allowed.size)
            rhs = g_xr[np.ix_(rows, allowed)].T
            if prior is not None:
                rhs = rhs + rho * prior[np.ix_(rows, allowed)].T
            phi[np.ix_(rows, allowed)] = np.linalg.solve(lhs, rhs).T
        return phi

    NOISE_MARGIN = 1.5
    """A direction of the regression's basis is kept when the data's energy in it exceeds
    this many times the noise energy ``C s^2`` (see :meth:`_noise_ridge`). The margin errs
    towards keeping: a kept direction the data hardly excites is priced by the metric
    (``z' M^-1 z``), a dropped one is a mode the model cannot predict. The unexcited
    directions of noisy windows measured at most about 1x the noise energy
    (``docs/plants.md``)."""

    REGRESSOR_FLOOR = 1e-9
    """Smallest ridge of the regression, relative to the regressors' largest eigenvalue."""

    def _noise_ridge(self, gram: np.ndarray, others: np.ndarray, g_xr: np.ndarray,
                     values: np.ndarray, vectors: np.ndarray) -> float:
        """The ridge ``rho = C s^2`` of the regression, ``s^2`` the residual variance a
        predicted row shows after the near-exact fit (measurement noise, and what a linear
        predictor cannot explain): regressor directions the data excites less than its
        noise are left to the prior (ridge regression; Hoerl & Kennard 1970)."""
        floor = self.REGRESSOR_FLOOR * values[0]
        coefficients = g_xr @ vectors / (values + floor)
        explained = np.einsum("ij,ij->", coefficients, g_xr @ vectors)
        residual = max(float(np.trace(gram[np.ix_(others, others)])) - explained, 0.0)
        columns = float(gram[-1, -1])  # the affine row of ones: the number of columns
        dof = max(columns - values.size, 1.0)
        self.residual_variance = residual / (others.size * dof)
        return max(columns * self.residual_variance, floor)

    def _track(self) -> bool:
        """One subspace-iteration step towards the leading eigenvectors of G, then the
        Rayleigh-Ritz rotation: ``Q = orth(G B)``, ``Q' G Q = V diag(l) V'``, ``B = Q V``,
        ``M^-1 = diag(1 / l)``. O(rows^2 r), independent of T."""
        gram = self.gram
        q, _ = np.linalg.qr(gram @ self.basis)
        values, vectors = np.linalg.eigh(q.T @ gram @ q)
        order = np.argsort(values)[::-1]
        self._set_basis(q @ vectors[:, order], values[order])
        return True

    def _recompute_metric(self) -> None:
        """``M^-1 = (B' G B + eps I)^-1`` from scratch (see :data:`METRIC_RIDGE`)."""
        values, vectors = np.linalg.eigh(self.basis.T @ self.gram @ self.basis)
        self.metric_inverse = (vectors / (np.maximum(values, 0.0) + self._ridge)) @ vectors.T


def _nested_order(groups: list[tuple[list[int], np.ndarray]], size: int) -> np.ndarray | None:
    """The regressors (0..size-1) ordered so that every group's allowed set is a prefix
    (the most often allowed first), or None when the sets are not nested."""
    if not groups:
        return None
    counts = np.zeros(size, dtype=int)
    for _, allowed in groups:
        counts[allowed] += 1
    order = np.argsort(-counts, kind="stable")
    for _, allowed in groups:
        if not np.array_equal(np.sort(order[: allowed.size]), allowed):
            return None
    return order


def _row_groups(mask: np.ndarray) -> list[tuple[list[int], np.ndarray]]:
    """The rows of a bool mask grouped by equal rows: (their indices, the columns they allow)."""
    groups: dict[bytes, list[int]] = {}
    for i, row in enumerate(mask):
        groups.setdefault(row.tobytes(), []).append(i)
    return [(rows, np.flatnonzero(mask[rows[0]])) for rows in groups.values()]
