"""Globally optimal L-infinity SfM with known rotations for 1D radial cameras (paper 002, Sec. 4.4).

For camera i with known rotation R_i and point j, the radial camera maps X_j to the 2-vector
``v_ij = R_i[:2] X_j + t_i`` (t_i: the first two translation components; t3, focal length and radial
distortion are not observed). The observed pixel x_ij, centred on the principal point, must lie on
the
line through the origin with direction v_ij; the residual (4) is the point-to-line distance

    r(v) = |(I - v v^T / |v|^2) x| = |x| |sin angle(v, x)|      (pixels),

quasiconvex on ``v^T x > 0``. Its sublevel set r <= eps is the three linear inequalities (16). This
module writes them with the unit vectors ``xh = x/|x|`` and ``xp = (xh_2, -xh_1)`` (dividing (16) by
|x| > 0 changes nothing, the constant of (15) is dimensionless):

    +-xp^T v <= c xh^T v,   xh^T v > 0,      c = eps / sqrt(|x|^2 - eps^2)   (eps < |x|);

for eps >= |x| the cone rows are void (any v with xh^T v > 0 has r <= |x| <= eps) and only
cheirality
is kept. Unit directions matter: with raw pixels, ``x^T v >= 1`` would be a much weaker scale bound
for
points near the principal point than for points at the border and makes the LP falsely tight.

The feasibility test at eps is one LP over t_i, X_j and a slack s:

    minimise s  s.t.  +-xp^T v - c xh^T v - s <= 0,   xh^T v >= b_o,   X_gauge = 0,   |t|, |X| <= U.

``xh^T v >= b_o`` is cheirality and also fixes the scale (the problem is otherwise homogeneous:
scaling all t and X by lambda > 0 scales every v); b_o = |x_o| / median |x| for the radial model
(at least FEAS_MIN_RHS), so that every point is asked for about the same depth, and 1 for the
pinhole model, whose h^T v is the depth. X of one point fixed at 0 fixes the translation gauge (the
rotation is known, so a translation and a scale are the whole gauge). The box U keeps the LP bounded
(without it a strictly feasible eps lets s -> -inf by scaling up). The sublevel set is non-empty iff
s* <= 0; every LP solution also certifies its own max residual as an upper bound, which is what the
bisection uses (the decision does not rest on the sign of s* alone).

The LP is assembled once per connected component as a column-wise sparse matrix with numpy; between
bisection steps only the values of the ``c`` entries and the bounds of void rows change: the value
array is recomputed in bulk (``A + c * B``) and the model passed again (see ``LP_UPDATE`` below for
the
measurement against ``changeCoeff``).

Solvers: by default (``lp_method='auto'``) each LP is solved by the structured primal-dual
interior point method of the C++ core (``radsfm/csrc/lp/known_rotation_ipm.h``): the points are
eliminated from every Newton system as in bundle adjustment, infeasibility is certified by a
weak-duality bound, and HiGHS (the LP passed as below) is the reference used by the tests and the
fallback for undecided small LPs. ``lp_method='ipm'|'simplex'`` uses HiGHS only.

The same machinery solves the classic pinhole known-rotation L-infinity problem (the paper's
baseline:
full t_i, normalised coordinates with a known focal length, distortion ignored, per-coordinate error
``|u v3 - v1| <= (eps/f) v3``) so the two can be compared on the same data.

Long module: one class, the LP of one component, whose assembly, in-place coefficient update and
three solvers (HiGHS interior point / dual simplex on the primal or dual form, and the C++
structured interior point) share its sparse arrays; splitting it would pass those arrays between
modules.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import highspy
import numpy as np

from radsfm import _core
from radsfm.config import KnownRotationConfig
from radsfm.errors import KnownRotationError
from radsfm.known_rotation.problem import KnownRotationProblem, pinhole_residuals, radial_residuals

INF = highspy.kHighsInf
# Cone rows whose constant exceeds this are treated as void (eps > |x| (1 - 5e-9)): the LP would
# only get badly scaled by them; the residual bound they drop is below 1e-8 relative.
C_MAX = 1e4
# Between bisection steps the changing coefficients (every cone-row entry) are replaced by a fresh
# passModel of the whole LP with the value array recomputed in numpy. Measured at 19k observations
# (primal LP: 58k rows, 329k nonzeros, 193k of them changing): values 3 ms + passModel 39 ms,
# against 272 ms for a Python loop of changeCoeff; the interior point method does not warm start
# anyway, so nothing is lost by passing the model again.
LP_UPDATE = "passModel"


def new_highs() -> highspy.Highs:
    """A silent HiGHS instance. HiGHS prints its banner on stdout (C level) when the first
    instance of the process is created, before any option can be set: that one is created with
    file descriptor 1 pointed at /dev/null."""
    global _BANNER_SHOWN
    if _BANNER_SHOWN:
        h = highspy.Highs()
    else:
        import ctypes
        import os
        import sys

        sys.stdout.flush()
        saved = os.dup(1)
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, 1)
            h = highspy.Highs()
            try:
                ctypes.CDLL(None).fflush(None)
            except (OSError, AttributeError):  # pragma: no cover - no libc symbol table
                pass
        finally:
            os.dup2(saved, 1)
            os.close(saved)
            os.close(null)
        _BANNER_SHOWN = True
    h.setOptionValue("output_flag", False)
    return h


_BANNER_SHOWN = False


# The bisection switches to warm-started simplex when eps_u - eps_l < HYBRID_GAP * eps_u, on
# components of at most HYBRID_MAX_OBS observations. Measured: hloc-sacre-coeur (5.9k
# observations) LP time 24.4 s -> 12.6 s (warm steps 0.06-0.9 s against 1.1-1.5 s of IPM); a
# synthetic 16.5k-observation scene 62 s -> 76 s (the cold simplex took 35 s and warm steps 3-12 s,
# no faster than the interior point method at that size).
HYBRID_GAP = 0.1
HYBRID_MAX_OBS = 8000


# Smallest cheirality right-hand side b_o of the L1 LP (relative to the median |x|): observations
# next to the principal point keep a cheirality bound that still fixes their side.
L1_MIN_RHS = 0.05
# The same for the feasibility LP of the bisection. There b_o = |x_o| / median |x| (radial) asks
# every point for about the same depth, xh^T v = |v_xy| ~ depth |x| / f >= b_o <=> depth >~ f /
# median |x|, where b_o = 1 asked the point nearest the principal point for a depth f / |x| times
# its pixel radius: with thousands of cameras some observation is within a pixel of it, the scale
# that satisfies it leaves the box |t|, |X| <= U, and feasible levels were certified infeasible
# (5000-camera ring: every level, against a true L-infinity error of 2.2 px). Feasibility itself
# does not depend on b_o > 0 (the constraints are homogeneous but for it); only the scale does.
FEAS_MIN_RHS = 1e-3
# The L1 LP of outlier removal by the structured IPM: its iteration budget, and the accuracy at
# which an iterate that did not meet the IPM's own tolerance (1e-9) is still taken (primal and
# dual residuals <= L1_MAX_RESIDUAL, relative gap <= L1_MAX_GAP). Where the L1 optimum is small
# (a few outliers among many points the box holds, BAL Ladybug as shipped: 1.3 against a scale
# of 17) the gap falls slowly; measured there: 2.1 after 100 iterations, 2.7e-5 from 140 on
# (where it stalls, primal residual 6e-13, dual residual 1.6e-6 against a cost of 1 per slack),
# the same 4 observations above the slack threshold from 120 on; 6 slacks >= 5e-4 x scale, every
# other one <= 2e-10 x scale. The slacks only need to be told apart, so the gap asked is 1e-4:
# the objective is then within 1e-4 (1 + opt) of the optimum, far below the threshold
# duality_tol x scale that a removed slack must exceed.
L1_MAX_ITERATIONS = 150
L1_MAX_GAP = 1e-4
L1_MAX_RESIDUAL = 1e-5


@dataclass
class L1Solution:
    """A solution of the L1 LP (``_KnownRotationLP.solve_l1``)."""

    t: np.ndarray  # (ni, d)
    X: np.ndarray  # (nj, 3)
    slack: np.ndarray  # (m,) s_o >= 0
    objective: float  # sum of the slacks
    status: str
    lp_time: float


@dataclass
class LPStep:
    eps: float
    feasible: bool
    slack: float
    max_residual: float  # of this LP's solution (inf if none)
    lp_time: float
    status: str


class _KnownRotationLP:
    """One connected component's LP, assembled once; ``solve(eps)`` re-passes changed values."""

    def __init__(
        self,
        R: np.ndarray,  # (I, 3, 3) local cameras
        obs_cam: np.ndarray,  # local indices
        obs_point: np.ndarray,
        x_centred: np.ndarray,
        num_points: int,
        options: KnownRotationConfig,
        model: str = "radial",
        focal: np.ndarray | None = None,
    ) -> None:
        self.model = model
        self.options = options
        self.R, self.obs_cam, self.obs_point, self.x = R, obs_cam, obs_point, x_centred
        self.focal = focal
        ni, nj, m = len(R), num_points, len(obs_cam)
        d = 2 if model == "radial" else 3
        self.d, self.ni, self.nj, self.m = d, ni, nj, m
        self.col_t, self.col_X = 0, d * ni
        self.col_s = d * ni + 3 * nj
        self.num_col = self.col_s + 1

        if model == "radial":
            nx = np.linalg.norm(x_centred, axis=1)
            xh = x_centred / np.maximum(nx, 1e-300)[:, None]
            xp = np.stack([xh[:, 1], -xh[:, 0]], axis=1)
            # cone rows: (a - c b)^T v - s <= 0 with a = +-xp, b = xh; cheirality h = xh.
            A = np.stack([xp, -xp], axis=1)  # (m, 2, d)
            B = np.stack([xh, xh], axis=1)
            H = xh
            self.norm_x = nx
        else:
            if focal is None:
                raise ValueError("the pinhole baseline needs focal lengths")
            u = x_centred / focal[obs_cam][:, None]
            z = np.zeros(m)
            o = np.ones(m)
            # +-(u1 v3 - v1) - (eps/f) v3 - s <= 0, same for y; cheirality v3 >= 1.
            ax = np.stack([-o, z, u[:, 0]], axis=1)
            ay = np.stack([z, -o, u[:, 1]], axis=1)
            A = np.stack([ax, -ax, ay, -ay], axis=1)  # (m, 4, 3)
            e3 = np.stack([z, z, o], axis=1)
            B = np.stack([e3] * 4, axis=1)
            H = e3
        nc = A.shape[1]
        self.nc = nc
        self.A, self.B, self.H = A, B, H  # (m, nc, d), (m, nc, d), (m, d): the structured IPM
        self.num_cone_rows = nc * m
        self.num_row = (nc + 1) * m
        # rows: cone rows of obs o are o*nc + k; cheirality rows nc*m + o.
        Rd = R[:, :d, :][obs_cam]  # (m, d, 3)
        # Coefficients of a row g^T v: X part g^T R_i[:d] (3), t part g (d).
        AX = np.einsum("mkd,mdc->mkc", A, Rd)  # (m, nc, 3)
        BX = np.einsum("mkd,mdc->mkc", B, Rd)
        HX = np.einsum("md,mdc->mc", H, Rd)  # (m, 3)
        cone_row = np.arange(nc * m).reshape(m, nc)
        colX = self.col_X + 3 * obs_point[:, None] + np.arange(3)[None, :]  # (m, 3)
        colT = self.col_t + d * obs_cam[:, None] + np.arange(d)[None, :]  # (m, d)
        rows_: list[np.ndarray] = []
        cols_: list[np.ndarray] = []
        va_: list[np.ndarray] = []
        vb_: list[np.ndarray] = []
        # cone rows, X part
        rows_.append(np.repeat(cone_row[:, :, None], 3, axis=2).ravel())
        cols_.append(np.repeat(colX[:, None, :], nc, axis=1).ravel())
        va_.append(AX.ravel())
        vb_.append(BX.ravel())
        # cone rows, t part
        rows_.append(np.repeat(cone_row[:, :, None], d, axis=2).ravel())
        cols_.append(np.repeat(colT[:, None, :], nc, axis=1).ravel())
        va_.append(A.ravel())
        vb_.append(B.ravel())
        # cone rows, slack
        rows_.append(cone_row.ravel())
        cols_.append(np.full(nc * m, self.col_s))
        va_.append(-np.ones(nc * m))
        vb_.append(np.zeros(nc * m))
        # cheirality rows
        ch_row = nc * m + np.arange(m)
        rows_.append(np.repeat(ch_row[:, None], 3, axis=1).ravel())
        cols_.append(colX.ravel())
        va_.append(HX.ravel())
        vb_.append(np.zeros(3 * m))
        rows_.append(np.repeat(ch_row[:, None], d, axis=1).ravel())
        cols_.append(colT.ravel())
        va_.append(H.ravel())
        vb_.append(np.zeros(d * m))
        rows = np.concatenate(rows_)
        cols = np.concatenate(cols_)
        va = np.concatenate(va_)
        vb = np.concatenate(vb_)
        # Exact zeros (e.g. e3 patterns of the pinhole rows) stay in the pattern: harmless.
        order = np.lexsort((rows, cols))
        self.index = rows[order].astype(np.int32)
        self.va = va[order]
        self.vb = vb[order]
        self.nz_row = rows[order]
        counts = np.bincount(cols, minlength=self.num_col)
        self.start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        self.num_nz = len(self.index)

        U = options.box
        self.col_lower = np.full(self.num_col, -U)
        self.col_upper = np.full(self.num_col, U)
        # Gauge: the point with the most observations at the origin.
        gauge = int(np.argmax(np.bincount(obs_point, minlength=nj)))
        self.gauge_point = gauge
        self.col_lower[self.col_X + 3 * gauge : self.col_X + 3 * gauge + 3] = 0.0
        self.col_upper[self.col_X + 3 * gauge : self.col_X + 3 * gauge + 3] = 0.0
        # Slack: bounded through the box except when every cone row is void.
        self.col_lower[self.col_s] = -C_MAX * 10 * U
        self.col_upper[self.col_s] = INF
        self.cost = np.zeros(self.num_col)
        self.cost[self.col_s] = 1.0
        # Right-hand sides of the cheirality rows: b_o of the feasibility LP (FEAS_MIN_RHS) and
        # of the L1 LP (``solve_l1``, L1_MIN_RHS); 1 for the pinhole model (h^T v: the depth).
        if model == "radial":
            rel = self.norm_x / np.median(self.norm_x)
            self.feas_rhs = np.maximum(rel, FEAS_MIN_RHS)
            self.cheir_rhs = np.maximum(rel, L1_MIN_RHS)
        else:
            self.feas_rhs = np.ones(m)
            self.cheir_rhs = np.ones(m)
        self.row_lower = np.concatenate([np.full(nc * m, -INF), self.feas_rhs])

        self.highs = new_highs()
        h = self.highs
        h.setOptionValue("random_seed", int(options.seed))
        h.setOptionValue("time_limit", float(options.time_limit))
        method = options.lp_method
        if method == "auto":
            # The structured IPM at every size: its camera Schur complement is dense or sparse
            # by the core's flop estimate (lp/sparse_camera_schur.h), so many cameras no longer
            # route the LP to HiGHS.
            method = "structured"
        self.method = method
        # HiGHS: the method itself, or the fallback of the structured solver.
        highs_method = "ipm" if method == "structured" else method
        self.highs_method = highs_method
        h.setOptionValue("solver", highs_method)
        self.structured_fallbacks = 0
        if highs_method == "ipm":
            # The solution is only used through its residuals: an interior (central) point is
            # what the bisection wants, a vertex from crossover costs time and has worse margins.
            h.setOptionValue("run_crossover", "off")
        self.lp_times: list[float] = []
        self.fallbacks = 0
        self.last_obs_weight: np.ndarray | None = None

    def cone_constants(self, eps: float) -> tuple[np.ndarray, np.ndarray]:
        """Per observation: the constant c of its cone rows at eps (15) and whether the rows
        are void (eps >= |x|: only cheirality)."""
        if self.model == "radial":
            nx = self.norm_x
            with np.errstate(divide="ignore", invalid="ignore"):
                c = eps / np.sqrt(np.maximum(nx * nx - eps * eps, 0.0))
            void = ~(c <= C_MAX)  # eps >= |x| (or nearly): only cheirality for this obs
            return np.where(void, 0.0, c), void
        assert self.focal is not None, "the pinhole LP needs focal lengths"
        return eps / self.focal[self.obs_cam], np.zeros(self.m, bool)

    def coefficients(self, eps: float) -> tuple[np.ndarray, np.ndarray]:
        """Matrix values and row upper bounds at eps."""
        m, nc = self.m, self.nc
        c, void = self.cone_constants(eps)
        c_row = np.repeat(c, nc)
        void_row = np.repeat(void, nc)
        c_all = np.concatenate([c_row, np.zeros(m)])
        values = self.va - c_all[self.nz_row] * self.vb
        row_upper = np.concatenate([np.where(void_row, INF, 0.0), np.full(m, INF)])
        return values, row_upper

    def solve(
        self,
        eps: float,
        warm_simplex: bool = False,
        need_duals: bool = False,
        retry_eps: float | None = None,
    ):
        """Returns (t (ni, d), X (nj, 3), slack, status string, LP seconds).

        ``warm_simplex``: the primal slack LP by dual simplex started from the basis of the
        previous warm-simplex solve (its own HiGHS instance). Only the coefficients of the cone
        rows change with eps, so near eps* the previous basis is a few pivots from the new
        optimum: measured on hloc-sacre-coeur 0.06-0.1 s per LP against 1.1-1.4 s for the
        interior point method (the first, cold, solve ~2 s). Its vertex solutions have max
        residual ~eps (no tightening of the upper bound), so the bisection uses it only once the
        bracket is narrow (``HYBRID_GAP``).

        ``retry_eps``: the lower level tried when the structured solver leaves eps undecided
        (default eps - tolerance / 2; the bisection passes the level that closes its bracket)."""
        self.last_eps = eps
        self.last_not_central = False
        if warm_simplex:
            return self._solve_primal(eps, warm=True)
        if self.method == "structured":
            out = self._solve_structured(eps, need_duals)
            if out is None and not need_duals:
                # Undecided: eps is within the solver's accuracy of eps* (|s*| ~ 1e-4 and
                # less). A level half a tolerance lower is as useful to the bisection and
                # easier to decide (infeasible by a wider margin, or feasible: then eps* is
                # lower still); the caller reads the level actually solved from last_eps.
                lower = eps - 0.5 * self.options.tolerance
                if retry_eps is not None and 0.0 < retry_eps < eps:
                    lower = retry_eps
                spent = self._structured_dt
                if lower > 0:
                    out = self._solve_structured(lower, need_duals)
                    if out is not None:
                        self.last_eps = lower
                        out = (*out[:4], out[4] + spent)
            if out is not None:
                return out
            if not need_duals and self.m > STRUCTURED_FALLBACK_MAX_OBS:
                # HiGHS would take minutes to hours on this LP this close to eps*: report the
                # level as undecided; the bisection stops with its bracket so far.
                return None, None, np.nan, "undecided (structured IPM)", self._structured_dt
            self.structured_fallbacks += 1
            if not need_duals:
                # Near eps* on real data with points at the box (hloc-sacre-coeur): the
                # warm-started dual simplex decides in 0.06-0.9 s where a cold IPX solve took
                # 4-7 s; its vertex is not central (the bisection ends with a central solve).
                out = self._solve_primal(eps, warm=True)
                self.last_not_central = True
                return out
        if self.options.lp_form == "dual":
            return self._solve_dual(eps)
        return self._solve_primal(eps)

    def _solve_structured(self, eps: float, need_duals: bool = False):
        """The LP at eps by the structured interior point method of the C++ core
        (``lp/known_rotation_ipm.h``: Schur complement on the points, as in bundle
        adjustment). Returns None when its answer is not decisive (not converged and |s*|
        within its duality gap): the caller then tries a slightly lower level, then HiGHS.

        Its LP has the same rows as the HiGHS one, each cone row scaled to unit norm in v (same
        feasible set, same sign of s*) and the slack bounded by s >= -1 as in the dual form.
        Unless ``need_duals`` (the outlier test reads the multipliers), the solver stops as
        soon as its multipliers certify infeasibility (weak-duality bound > 0, returned as s).
        """
        t_start = time.perf_counter()
        r = self._run_ipm(eps, early_stop=not need_duals)
        dt = time.perf_counter() - t_start
        self.lp_times.append(dt)
        self._structured_dt = dt
        s_val = float(r["s"])
        reason = int(r["stop_reason"])
        if reason == 2:
            s_val = float(r["lower_bound"])  # > 0: certified infeasible
            self.last_not_central = True
        decisive = reason in (1, 2) or (
            r["primal_residual"] <= 1e-6 and abs(s_val) > 10 * r["gap"] * (1 + abs(s_val))
        )
        if not decisive:
            return None
        t = np.asarray(r["t"])
        X = np.asarray(r["X"])
        self.last_obs_weight = np.asarray(r["lam_obs"])
        how = {1: "optimal", 2: "infeasible certified"}.get(reason, "best iterate")
        schur = "point" if r["point_schur"] else "sparse" if r["sparse_schur"] else "dense"
        name = f"Optimal (structured IPM, {how}, {r['iterations']} it, {schur} Schur)"
        return t, X, s_val, name, dt

    def _structured_arrays(self) -> None:
        """The contiguous per-observation arrays the C++ solver reads (made once)."""
        if not hasattr(self, "_Rd_obs"):
            d = self.d
            self._Rd_obs = np.ascontiguousarray(self.R[:, :d, :][self.obs_cam])
            self._A = np.ascontiguousarray(self.A)
            self._B = np.ascontiguousarray(self.B)
            self._H = np.ascontiguousarray(self.H)
            self._cam64 = np.ascontiguousarray(self.obs_cam, np.int64)
            self._pt64 = np.ascontiguousarray(self.obs_point, np.int64)

    def _warm_highs(self):
        if getattr(self, "_warm", None) is None:
            h = new_highs()
            h.setOptionValue("random_seed", int(self.options.seed))
            h.setOptionValue("time_limit", float(self.options.time_limit))
            h.setOptionValue("solver", "simplex")
            self._warm = h
            self._warm_basis = None
        return self._warm

    def _check_time_limit(self, status, eps: float) -> None:
        if status == highspy.HighsModelStatus.kTimeLimit:
            raise KnownRotationError(
                f"HiGHS hit the time limit ({self.options.time_limit:g} s) on an LP with "
                f"{self.num_row} rows and {self.num_col} columns (eps {eps:.4g} px)"
            )

    def _run_warm(self, lp, eps):
        h = self._warm_highs()
        t0 = time.perf_counter()
        if h.passModel(lp) == highspy.HighsStatus.kError:
            raise KnownRotationError("HiGHS rejected the LP (passModel failed)")
        if self._warm_basis is not None:
            h.setBasis(self._warm_basis)
        h.run()
        status = h.getModelStatus()
        if status == highspy.HighsModelStatus.kOptimal:
            self._warm_basis = h.getBasis()
        dt = time.perf_counter() - t0
        self.lp_times.append(dt)
        self._check_time_limit(status, eps)
        return status, h.modelStatusToString(status), dt

    def _run(self, lp, eps):
        h = self.highs
        t0 = time.perf_counter()
        if h.passModel(lp) == highspy.HighsStatus.kError:
            raise KnownRotationError("HiGHS rejected the LP (passModel failed)")
        h.run()
        status = h.getModelStatus()
        if status == highspy.HighsModelStatus.kUnknown and self.highs_method == "ipm":
            # IPX without crossover sometimes stops with "no progress": crossover, then simplex.
            for opt, val, back in (("run_crossover", "on", "off"), ("solver", "simplex", "ipm")):
                h.setOptionValue(opt, val)
                h.clearSolver()
                h.run()
                status = h.getModelStatus()
                h.setOptionValue(opt, back)
                self.fallbacks += 1
                if status != highspy.HighsModelStatus.kUnknown:
                    break
        dt = time.perf_counter() - t0
        self.lp_times.append(dt)
        name = h.modelStatusToString(status)
        self._check_time_limit(status, eps)
        return status, name, dt

    def _solve_primal(self, eps: float, warm: bool = False):
        values, row_upper = self.coefficients(eps)
        lp = highspy.HighsLp()
        lp.num_col_ = self.num_col
        lp.num_row_ = self.num_row
        lp.col_cost_ = self.cost
        lp.col_lower_ = self.col_lower
        lp.col_upper_ = self.col_upper
        lp.row_lower_ = self.row_lower
        lp.row_upper_ = row_upper
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.num_col_ = self.num_col
        lp.a_matrix_.num_row_ = self.num_row
        lp.a_matrix_.start_ = self.start
        lp.a_matrix_.index_ = self.index
        lp.a_matrix_.value_ = values
        status, name, dt = self._run_warm(lp, eps) if warm else self._run(lp, eps)
        h = self._warm if warm else self.highs
        if status == highspy.HighsModelStatus.kInfeasible:
            return None, None, np.inf, name, dt
        if status != highspy.HighsModelStatus.kOptimal:
            raise KnownRotationError(f"HiGHS failed on the LP at eps {eps:.4g} px: {name}")
        sol = np.asarray(h.getSolution().col_value)
        t = sol[: self.col_X].reshape(self.ni, self.d)
        X = sol[self.col_X : self.col_s].reshape(self.nj, 3)
        return t, X, float(sol[self.col_s]), name, dt

    def _build_dual_pattern(self) -> None:
        """Row-wise pattern of the dual: primal entries (row j = primal column), then w in the
        slack row and the box duals (x_j >= -U: +1, -x_j >= -U: -1) of every t/X column."""
        nr, ns = self.num_row, self.col_s
        prim_col = np.repeat(np.arange(self.num_col), np.diff(self.start))
        rows = np.concatenate([prim_col, [ns], np.repeat(np.arange(ns), 2)])
        cols = np.concatenate([self.index, [nr], nr + 1 + np.arange(2 * ns)])
        self._dual_extra_values = np.concatenate([[1.0], np.tile([1.0, -1.0], ns)])
        perm = np.lexsort((cols, rows))
        self._dual_perm = perm
        self._dual_index = cols[perm].astype(np.int32)
        self._dual_start = np.concatenate(
            [[0], np.cumsum(np.bincount(rows, minlength=self.num_col))]
        ).astype(np.int32)
        self._num_dual_cols = nr + 1 + 2 * ns

    def _solve_dual(self, eps: float):
        """The LP dual, passed explicitly (the primal is tall: 3 rows per observation against
        2-3 columns per camera and 3 per point; its dual has one row per primal column, so the
        interior point normal equations are tiny and the simplex basis too).

        Primal:  min s  s.t.  -g_r^T x + s >= 0 (cone rows),  h^T x >= b (cheirality),
            s >= -1,  -U <= x <= U.  The slack bound -1 stops s at "margin 1" once eps is
            strictly feasible, so the optimal face is the (boxed) set of points with margin >= 1
            and the interior point method returns a central point of it: its max residual is
            well below eps, which tightens the upper bound (a vertex is much worse).
        Dual:  min  -b^T z + w + U sum(mu)  s.t.  sum_r lam_r a_r + mu+ - mu- = c  (one
            equality per primal column, c = e_s; gauge rows free), lam, mu >= 0 (void cone rows
            fixed at 0), w >= 0 for s >= -1.
        The primal point is minus HiGHS's row duals of this LP; s* = -(dual optimum).
        """
        values, row_upper = self.coefficients(eps)
        nr, ncol = self.num_row, self.num_col
        if not hasattr(self, "_dual_index"):
            self._build_dual_pattern()
        # cone rows flipped to the >= form: -(G x - s) >= 0
        vals = np.where(self.nz_row < self.num_cone_rows, -values, values)
        value = np.concatenate([vals, self._dual_extra_values])[self._dual_perm]
        start, index = self._dual_start, self._dual_index
        nd = self._num_dual_cols
        cost = np.concatenate(
            [
                np.zeros(self.num_cone_rows),
                -self.feas_rhs,
                [1.0],
                np.full(2 * self.col_s, self.options.box),
            ]
        )
        col_upper = np.concatenate(
            [
                np.where(row_upper[: self.num_cone_rows] >= INF, 0.0, INF),
                np.full(self.m + 1 + 2 * self.col_s, INF),
            ]
        )
        g = self.col_X + 3 * self.gauge_point
        col_upper[nr + 1 + 2 * g : nr + 1 + 2 * (g + 3)] = 0.0  # gauge: no box duals
        row_lo = np.zeros(ncol)
        row_lo[self.col_s] = 1.0
        row_up = row_lo.copy()
        row_lo[g : g + 3] = -INF
        row_up[g : g + 3] = INF
        lp = highspy.HighsLp()
        lp.num_col_ = nd
        lp.num_row_ = ncol
        lp.col_cost_ = cost
        lp.col_lower_ = np.zeros(nd)
        lp.col_upper_ = col_upper
        lp.row_lower_ = row_lo
        lp.row_upper_ = row_up
        lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
        lp.a_matrix_.num_col_ = nd
        lp.a_matrix_.num_row_ = ncol
        lp.a_matrix_.start_ = start
        lp.a_matrix_.index_ = index
        lp.a_matrix_.value_ = value
        status, name, dt = self._run(lp, eps)
        if status == highspy.HighsModelStatus.kUnbounded or (
            status == highspy.HighsModelStatus.kUnboundedOrInfeasible
        ):
            return None, None, np.inf, name, dt  # primal infeasible: cheirality impossible
        if status == highspy.HighsModelStatus.kInfeasible:
            raise KnownRotationError(f"dual LP infeasible at eps {eps:.4g} px (unexpected)")
        if status != highspy.HighsModelStatus.kOptimal:
            raise KnownRotationError(f"HiGHS failed on the LP at eps {eps:.4g} px: {name}")
        hs = self.highs.getSolution()
        lam = np.asarray(hs.col_value)
        # Per observation: the multipliers of its rows (cone and cheirality); at an infeasible
        # eps their support is the set of observations that cannot be fitted together.
        self.last_obs_weight = (
            lam[: self.num_cone_rows].reshape(self.m, self.nc).sum(1)
            + lam[self.num_cone_rows : self.num_row]
        )
        sol = -np.asarray(hs.row_dual)
        sol[g : g + 3] = 0.0
        t = sol[: self.col_X].reshape(self.ni, self.d)
        X = sol[self.col_X : self.col_s].reshape(self.nj, 3)
        s_val = -float(self.highs.getInfo().objective_function_value)
        return t, X, s_val, name, dt

    def solve_l1(self, eps: float) -> L1Solution:
        """The L1 LP of outlier removal by duality at eps (Olsson, Eriksson & Hartley 2010):

            minimise sum_o s_o  s.t.  g_ok^T v_o <= s_o  (cone rows, unit norm in v),
                                      h_o^T v_o >= b_o - s_o  (cheirality),  s_o >= 0,  box,

        the feasibility LP at eps with one slack per observation shared by all its rows. Its
        optimum is 0 iff the eps-sublevel set meets the box; otherwise the slacks name the
        observations the best compromise cannot fit (see ``bisection`` for what that
        guarantees). By the structured interior point method where it is used (the slacks are
        eliminated per observation, ``lp/known_rotation_ipm.h``), else / if undecided by
        HiGHS's interior point method on the same LP.

        Cheirality rows get the slack too: the sign of a radial camera's cheirality is read
        from the measured direction (h_o = x_o/|x_o|), so an observation moved to a random
        pixel is on the wrong side of the optical axis half the time, and with hard cheirality
        rows the LP was infeasible outright on a synthetic scene with 2% such outliers. Their
        right-hand side is b_o = |x_o| / median |x| instead of 1 (any b_o > 0 gives the same
        feasible cone up to scale, so the optimum's sign is unchanged): v_o has length about
        |x_o| depth / f, so b_o = 1 would tie the scale to the observation nearest the principal
        point and make it cheap for the L1 objective to shrink the whole solution below its
        cheirality bounds (measured: 590 of 5,370 good observations with a positive slack with
        b_o = 1, 168 with b_o as here, every outlier positive in both).
        """
        t_start = time.perf_counter()
        out = self._solve_l1_structured(eps) if self.method == "structured" else None
        if out is None and self.method == "structured" and self.m > STRUCTURED_FALLBACK_MAX_OBS:
            # As for the feasibility LP: HiGHS would take minutes here (measured: ~5 min, then
            # "no progress", on the L1 LP of a 104k-observation scene). Undecided.
            self.l1_failed_time = time.perf_counter() - t_start
            raise KnownRotationError(
                f"the structured IPM did not converge on the L1 LP ({self.m} observations; "
                f"no HiGHS fallback above {STRUCTURED_FALLBACK_MAX_OBS})"
            )
        if out is None:
            out = self._solve_l1_highs(eps)
        out.lp_time = time.perf_counter() - t_start
        self.lp_times.append(out.lp_time)
        return out

    def _run_ipm(self, eps: float, **kwargs):
        """The structured IPM (``_core.known_rotation_lp_ipm``) on this LP at ``eps``; ``kwargs``
        select its mode (``early_stop``, or ``l1`` with ``cheir_rhs``); the cheirality right-hand
        sides are the feasibility LP's (``feas_rhs``) unless given."""
        c, void = self.cone_constants(eps)
        self._structured_arrays()
        kwargs.setdefault("cheir_rhs", np.ascontiguousarray(self.feas_rhs, float))
        return _core.known_rotation_lp_ipm(
            self._Rd_obs,
            self._cam64,
            self._pt64,
            self._A,
            self._B,
            self._H,
            np.ascontiguousarray(c, float),
            np.ascontiguousarray(void, bool),
            self.ni,
            self.nj,
            self.gauge_point,
            float(self.options.box),
            **kwargs,
        )

    def _solve_l1_structured(self, eps: float) -> L1Solution | None:
        r = self._run_ipm(eps, l1=True, cheir_rhs=np.ascontiguousarray(self.cheir_rhs, float),
                          max_iterations=L1_MAX_ITERATIONS)  # fmt: skip
        ok = bool(r["converged"]) or (
            max(r["primal_residual"], r["dual_residual"]) <= L1_MAX_RESIDUAL
            and r["gap"] <= L1_MAX_GAP
        )
        if not ok:
            self.structured_fallbacks += 1
            return None
        return L1Solution(
            np.asarray(r["t"]),
            np.asarray(r["X"]),
            np.maximum(np.asarray(r["slack_obs"]), 0.0),
            float(r["s"]),
            f"Optimal (structured IPM, L1, {r['iterations']} it)",
            0.0,
        )

    def _solve_l1_highs(self, eps: float) -> L1Solution:
        """The L1 LP by HiGHS's interior point method (no crossover): the t, X columns of the
        feasibility LP (cone rows scaled to unit norm in v as in the structured solver, so both
        solve the same LP), the common slack column replaced by one column per observation."""
        m, nc, ns = self.m, self.nc, self.col_s
        values, row_upper = self.coefficients(eps)
        c, _ = self.cone_constants(eps)
        norm = np.linalg.norm(self.A - c[:, None, None] * self.B, axis=2).ravel()
        row_scale = np.concatenate([1.0 / np.where(norm > 0, norm, 1.0), np.ones(m)])
        end = int(self.start[ns])
        cone_rows = (np.arange(m)[:, None] * nc + np.arange(nc)[None, :]).reshape(m, nc)
        s_index = np.concatenate([cone_rows, (nc * m + np.arange(m))[:, None]], axis=1)
        s_value = np.concatenate([-np.ones((m, nc)), np.ones((m, 1))], axis=1)
        lp = highspy.HighsLp()
        lp.num_col_ = ns + m
        lp.num_row_ = self.num_row
        lp.col_cost_ = np.concatenate([np.zeros(ns), np.ones(m)])
        lp.col_lower_ = np.concatenate([self.col_lower[:ns], np.zeros(m)])
        lp.col_upper_ = np.concatenate([self.col_upper[:ns], np.full(m, INF)])
        lp.row_lower_ = np.concatenate([np.full(nc * m, -INF), self.cheir_rhs])
        lp.row_upper_ = row_upper
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.num_col_ = ns + m
        lp.a_matrix_.num_row_ = self.num_row
        lp.a_matrix_.start_ = np.concatenate(
            [self.start[: ns + 1], end + (nc + 1) * np.arange(1, m + 1)]
        ).astype(np.int32)
        lp.a_matrix_.index_ = np.concatenate([self.index[:end], s_index.ravel()]).astype(np.int32)
        lp.a_matrix_.value_ = np.concatenate(
            [(values * row_scale[self.nz_row])[:end], s_value.ravel()]
        )
        h = new_highs()
        h.setOptionValue("random_seed", int(self.options.seed))
        h.setOptionValue("time_limit", float(self.options.time_limit))
        h.setOptionValue("solver", "ipm")
        h.setOptionValue("run_crossover", "off")
        if h.passModel(lp) == highspy.HighsStatus.kError:
            raise KnownRotationError("HiGHS rejected the L1 LP (passModel failed)")
        h.run()
        status = h.getModelStatus()
        for opt, val in (("run_crossover", "on"), ("solver", "simplex")):
            if status != highspy.HighsModelStatus.kUnknown:
                break
            # IPX without crossover sometimes stops with "no progress": crossover, then simplex
            h.setOptionValue(opt, val)
            h.clearSolver()
            h.run()
            status = h.getModelStatus()
            self.fallbacks += 1
        self._check_time_limit(status, eps)
        if status != highspy.HighsModelStatus.kOptimal:
            raise KnownRotationError(
                f"HiGHS failed on the L1 LP at eps {eps:.4g} px: {h.modelStatusToString(status)}"
            )
        sol = np.asarray(h.getSolution().col_value)
        return L1Solution(
            sol[: self.col_X].reshape(self.ni, self.d),
            sol[self.col_X : ns].reshape(self.nj, 3),
            np.maximum(sol[ns:], 0.0),
            float(h.getInfo().objective_function_value),
            "Optimal (HiGHS IPM, L1)",
            0.0,
        )

    def residuals(self, t, X) -> np.ndarray:
        if self.model == "radial":
            return radial_residuals(self.R, t, X, self.obs_cam, self.obs_point, self.x)
        return pinhole_residuals(self.R, t, X, self.obs_cam, self.obs_point, self.x, self.focal)


# The structured interior point method (C++ core) is 'auto' at every size; measured on a synthetic
# 27.7k-observation scene (40 cameras): 0.4-1.0 s per LP against 3-5.5 s for HiGHS's IPX on the
# dual form. With the sparse camera Schur complement (lp/sparse_camera_schur.h) one LP of the
# synthetic ring scene with 5,000 cameras / 485k observations took 23.6 s CPU (radsfm bench
# known-rotation, scaling, has the whole solves).
# Above this many observations an undecided structured solve is not handed to HiGHS (which
# took 5 s at 28k observations within 1e-4 of eps*, but hit its 300 s limit on BAL ladybug
# (25k observations, points at the box) and at 104k).
STRUCTURED_FALLBACK_MAX_OBS = 10_000


def feasibility_lp(problem: KnownRotationProblem, eps: float, options=None, model="radial"):
    """One LP of the family at a fixed eps on the whole problem: (slack*, status, LP object)."""
    options = options or KnownRotationConfig()
    lp = _KnownRotationLP(
        problem.R,
        problem.obs_cam,
        problem.obs_point,
        problem.centred(),
        problem.num_points,
        options,
        model,
        problem.focal,
    )
    t, X, s, status, _ = lp.solve(eps)
    return s, status, lp
