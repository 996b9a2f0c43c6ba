// Mehrotra predictor-corrector for the known-rotation LP; see the header for the LP and the
// Schur complement. Notation (Nocedal & Wright, Sec. 14.2, inequality form):
//   primal residual rp = G y + w - h, dual residual rd = G^T lam + c_cost, complementarity w lam,
//   Newton:  G dy + dw = -rp,  G^T dlam = -rd,  lam dw + w dlam = rc
//   => dlam = D (G dy + rp) + rc / w,  N dy = -rd - G^T (D rp + rc / w),  D = lam / w.
#include "lp/known_rotation_ipm.h"

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <stdexcept>

#include "lp/sparse_camera_schur.h"

namespace radsfm::lp {
namespace {

using Eigen::Matrix3d;
using Eigen::MatrixXd;
using Eigen::Vector3d;
using Eigen::VectorXd;

// Largest stacked point-camera coupling (entries) eliminated by one dense rank update.
constexpr double kMaxDenseCoupling = 2.5e7;
// Auto choice of the camera Schur complement: sparse where its estimated flops, times this
// penalty for the simplicial (unblocked) factorisation against the dense blocked one, are fewer
// than the dense assembly and Cholesky; never dense above kMaxDenseCameraUnknowns (memory:
// 8 n^2 bytes), never sparse below kMinSparseCameraUnknowns (nothing to gain).
constexpr double kSparseFlopPenalty = 4.0;
constexpr int kMaxDenseCameraUnknowns = 12000;
constexpr int kMinSparseCameraUnknowns = 200;
// The dense camera Schur complement's rank update is one GEMM over the stacked 3J x n coupling
// (vectorised, but 3J n^2 flops however short the tracks) or a loop over the observation pairs
// of each track (sum_j len_j^2 small blocks). The stacked product is taken where its flops are
// below this factor times the loop's: BAL Ladybug (49 cameras, 7776 points of ~4 views, 31k
// observations) is 2.3e8 against ~3e6 flops, and the loop made its iterations 3x faster.
constexpr double kStackedFlopAdvantage = 8.0;

// Slack / multiplier pairs of the box rows (+y <= U and -y <= U per boxed variable).
struct BoxPair {
  VectorXd wp, wm, lp, lm;
};

template <int D>
class Solver {
 public:
  using VecD = Eigen::Matrix<double, D, 1>;
  using MatD = Eigen::Matrix<double, D, D>;
  using Mat3D = Eigen::Matrix<double, 3, D>;
  using MatD3 = Eigen::Matrix<double, D, 3>;

  Solver(const KnownRotationLPData& data, const double* c, const uint8_t* void_obs,
         const IpmOptions& options)
      : data_(data), opt_(options) {
    l1_ = data.l1;
    m_ = data.num_observations();
    ni_ = data.num_cameras;
    nj_ = data.num_points;
    nu_ = D * ni_ + 1;
    U_ = data.box;
    R_.resize(m_);
    for (int o = 0; o < m_; ++o) {
      for (int a = 0; a < D; ++a)
        for (int b = 0; b < 3; ++b) R_[o](a, b) = data.Rd[(o * D + a) * 3 + b];
      if (data.pt[o] == data.gauge) R_[o].setZero();
    }
    // Rows grouped by observation: cone rows (unless void), then cheirality.
    obs_start_.assign(m_ + 1, 0);
    const int nc = data.nc;
    for (int o = 0; o < m_; ++o) {
      if (!void_obs[o]) {
        for (int k = 0; k < nc; ++k) {
          VecD g;
          for (int a = 0; a < D; ++a)
            g[a] = data.A[(o * nc + k) * D + a] - c[o] * data.B[(o * nc + k) * D + a];
          const double n = g.norm();
          if (!(n > 0)) continue;  // 0 <= s: not a constraint on v (cannot happen for eps < |x|)
          g_.push_back(g / n);
          sc_.push_back(l1_ ? 0.0 : -1.0 / n);  // L1 mode: the row's slack is s_o (coef -1)
          h_.push_back(0.0);
        }
      }
      VecD hv;
      for (int a = 0; a < D; ++a) hv[a] = -data.H[o * D + a];
      g_.push_back(hv);
      sc_.push_back(0.0);
      h_.push_back(data.cheir_rhs.empty() ? -1.0 : -data.cheir_rhs[o]);
      obs_start_[o + 1] = static_cast<int>(g_.size());
    }
    nr_ = static_cast<int>(g_.size());
    // Observations grouped by point (CSR) for the elimination of the points.
    pt_start_.assign(nj_ + 1, 0);
    for (int o = 0; o < m_; ++o) ++pt_start_[data.pt[o] + 1];
    for (int j = 0; j < nj_; ++j) pt_start_[j + 1] += pt_start_[j];
    pt_obs_.resize(m_);
    std::vector<int> fill(pt_start_.begin(), pt_start_.end() - 1);
    for (int o = 0; o < m_; ++o) pt_obs_[fill[data.pt[o]]++] = o;
    maskX_ = VectorXd::Ones(3 * nj_);
    maskX_.segment<3>(3 * data.gauge).setZero();
    choose_schur();
  }

  IpmResult run() {
    VectorXd X = VectorXd::Zero(3 * nj_), t = VectorXd::Zero(D * ni_);
    double s = 0.0;
    std::vector<VecD> v(m_);
    VectorXd Gy(nr_);
    // L1 mode: per-observation slacks s_o >= 0 (so), with the slack / multiplier pair (wb, zb)
    // of their bound rows -s_o <= 0. Empty otherwise.
    const int mb = l1_ ? m_ : 0;
    VectorXd so = VectorXd::Ones(mb), wb = VectorXd::Ones(mb), zb = VectorXd::Constant(mb, 0.5);
    const VectorXd* sop = l1_ ? &so : nullptr;
    apply_G(X, t, s, v, Gy, sop);
    VectorXd w(nr_), lam(nr_);
    const int ncone = nr_ - m_;
    for (int r = 0; r < nr_; ++r) {
      w[r] = std::max(h_[r] - Gy[r], 1.0);
      // Multipliers summing to the cost of s: its dual residual starts at ~0.
      lam[r] = 0.5 / std::max(ncone, 1);
    }
    BoxPair bx{VectorXd::Constant(3 * nj_, U_), VectorXd::Constant(3 * nj_, U_), maskX_ / U_,
               maskX_ / U_};
    BoxPair bt{VectorXd::Constant(D * ni_, U_), VectorXd::Constant(D * ni_, U_),
               VectorXd::Constant(D * ni_, 1.0 / U_), VectorXd::Constant(D * ni_, 1.0 / U_)};
    double ws = std::max(1.0 + s, 1.0), ls = 0.5;
    const double n_comp = nr_ + 2.0 * maskX_.sum() + 2.0 * D * ni_ + 1.0 + mb;
    if (opt_.mehrotra_start) {
      if (!mehrotra_start(X, t, s, w, lam, bx, bt, ws, ls, so, wb, zb)) {
        IpmResult fail;
        fail.t.assign(D * ni_, 0.0);
        fail.X.assign(3 * nj_, 0.0);
        fail.lam_obs.assign(m_, 0.0);
        return fail;
      }
    }

    IpmResult res;
    VectorXd rp(nr_), rdX(3 * nj_), rdt(D * ni_);
    VectorXd rpXp(3 * nj_), rpXm(3 * nj_), rptp(D * ni_), rptm(D * ni_);
    VectorXd Dr(nr_), rpb(mb), rdso(mb), gso(mb), Db(mb);
    int it = 0;
    double rp_norm = INFINITY, rd_norm = INFINITY, gap = INFINITY;
    double lower_bound = -INFINITY;
    double best_merit = INFINITY, bs = s, b_rp = INFINITY, b_rd = INFINITY, b_gap = INFINITY;
    VectorXd bX = X, bt_ = t, blam = lam, bso = so;
    for (it = 1; it <= opt_.max_iterations; ++it) {
      apply_G(X, t, s, v, Gy, sop);
      rp = Gy + w - Eigen::Map<const VectorXd>(h_.data(), nr_);
      if (l1_) rpb = -so + wb;
      rpXp = (X + bx.wp - VectorXd::Constant(3 * nj_, U_)).cwiseProduct(maskX_);
      rpXm = (-X + bx.wm - VectorXd::Constant(3 * nj_, U_)).cwiseProduct(maskX_);
      rptp = t + bt.wp - VectorXd::Constant(D * ni_, U_);
      rptm = -t + bt.wm - VectorXd::Constant(D * ni_, U_);
      const double rps = -s + ws - 1.0;
      double gs = apply_GT(lam, rdX, rdt, l1_ ? &gso : nullptr);
      if (l1_) rdso = gso - zb + VectorXd::Ones(mb);  // cost 1 per s_o
      // A rigorous lower bound on s* from the row multipliers alone (weak duality): for any
      // kappa lam >= 0 with kappa sum lam_r |sc_r| <= 1, minimising the Lagrangian over the box
      // and s gives  kappa sum_cheirality lam_r - (1 - kappa sum lam_r |sc_r|)
      //              - U kappa |G^T lam|_1   (G^T lam restricted to the boxed X, t), where
      // the cheirality multipliers are weighted by their right-hand sides b_o (-h of the row).
      if (!l1_) {
        const double sum_sc = -gs;
        const double kappa = sum_sc > 1.0 ? 1.0 / sum_sc : 1.0;
        double cheir = 0.0;
        for (int o = 0; o < m_; ++o) {
          const int r = obs_start_[o + 1] - 1;
          cheir += -h_[r] * lam[r];
        }
        lower_bound = kappa * cheir - (1.0 - kappa * sum_sc) -
                      U_ * kappa * (rdX.cwiseProduct(maskX_).lpNorm<1>() + rdt.lpNorm<1>());
      }
      rdX = (rdX + bx.lp - bx.lm).cwiseProduct(maskX_);
      rdt += bt.lp - bt.lm;
      const double rds = gs - ls + 1.0;
      const double comp = w.dot(lam) + bx.wp.dot(bx.lp) + bx.wm.dot(bx.lm) + bt.wp.dot(bt.lp) +
                          bt.wm.dot(bt.lm) + ws * ls + wb.dot(zb);
      const double mu = comp / n_comp;
      rp_norm = std::max({rp.lpNorm<Eigen::Infinity>(), rpXp.lpNorm<Eigen::Infinity>(),
                          rpXm.lpNorm<Eigen::Infinity>(), rptp.lpNorm<Eigen::Infinity>(),
                          rptm.lpNorm<Eigen::Infinity>(), std::abs(rps),
                          l1_ ? rpb.lpNorm<Eigen::Infinity>() : 0.0});
      rd_norm = std::max({rdX.lpNorm<Eigen::Infinity>(), rdt.lpNorm<Eigen::Infinity>(),
                          std::abs(rds), l1_ ? rdso.lpNorm<Eigen::Infinity>() : 0.0});
      double hl = 0.0;
      for (int r = 0; r < nr_; ++r) hl += h_[r] * lam[r];
      const double dual_obj =
          -hl - U_ * (bx.lp.sum() + bx.lm.sum() + bt.lp.sum() + bt.lm.sum()) - ls;
      // Primal objective: s, plus sum_o s_o in the L1 mode (the bound rows of s_o have h = 0,
      // nothing to add to the dual objective).
      const double primal_obj = l1_ ? s + so.sum() : s;
      gap = std::abs(primal_obj - dual_obj) / (1.0 + std::abs(primal_obj));
      const double tol = opt_.tolerance;
      if (!std::isfinite(rp_norm) || !std::isfinite(rd_norm) || !std::isfinite(mu)) break;
      // Keep the best iterate by its worst scaled optimality measure: past the attainable
      // accuracy the iterates of a degenerate LP can drift (mu ~ 1e-20 with growing rd).
      const double merit = std::max({rp_norm / (1 + U_), rd_norm / 10, gap / 100});
      auto keep = [&] {
        bX = X;
        bt_ = t;
        bs = s;
        blam = lam;
        bso = so;
        b_rp = rp_norm;
        b_rd = rd_norm;
        b_gap = gap;
      };
      if (merit < best_merit) {
        best_merit = merit;
        keep();
      }
      if (merit <= tol) {
        res.converged = true;
        res.stop_reason = 1;
        break;
      }
      if (opt_.early_stop && !l1_) {
        // The bisection only needs the sign of s*: stop once the multipliers certify s* > 0.
        // (Feasible levels run to convergence: their central solution is the one kept, and
        // an early primal feasible iterate was measured to recover the geometry worse.)
        if (lower_bound > 0) {
          keep();
          res.stop_reason = 2;
          break;
        }
      }
      if (mu < 1e-18) break;

      for (int r = 0; r < nr_; ++r) Dr[r] = lam[r] / w[r];
      const VectorXd DXp = bx.lp.cwiseQuotient(bx.wp), DXm = bx.lm.cwiseQuotient(bx.wm);
      const VectorXd Dtp = bt.lp.cwiseQuotient(bt.wp), Dtm = bt.lm.cwiseQuotient(bt.wm);
      const double Ds = ls / ws;
      if (l1_) Db = zb.cwiseQuotient(wb);
      if (!factorise(Dr, DXp + DXm, Dtp + Dtm, Ds, Db)) break;

      // One Newton direction for complementarity targets rc (rows, boxes, slack bound).
      struct Dir {
        VectorXd dX, dt, dw, dl, dwXp, dwXm, dlXp, dlXm, dwtp, dwtm, dltp, dltm, dso, dwb, dzb;
        double ds, dws, dls;
      };
      auto direction = [&](const VectorXd& rc, const VectorXd& rcXp, const VectorXd& rcXm,
                           const VectorXd& rctp, const VectorXd& rctm, double rcs,
                           const VectorXd& rcb) {
        Dir dd;
        VectorXd q = Dr.cwiseProduct(rp) + rc.cwiseQuotient(w);
        VectorXd qX(3 * nj_), qt(D * ni_), qso(mb);
        const double qs = apply_GT(q, qX, qt, l1_ ? &qso : nullptr);
        const VectorXd qXp = DXp.cwiseProduct(rpXp) + rcXp.cwiseQuotient(bx.wp);
        const VectorXd qXm = DXm.cwiseProduct(rpXm) + rcXm.cwiseQuotient(bx.wm);
        const VectorXd qtp = Dtp.cwiseProduct(rptp) + rctp.cwiseQuotient(bt.wp);
        const VectorXd qtm = Dtm.cwiseProduct(rptm) + rctm.cwiseQuotient(bt.wm);
        const double qsb = Ds * rps + rcs / ws;
        VectorXd rX = (-rdX - (qX + qXp - qXm)).cwiseProduct(maskX_);
        VectorXd rt = -rdt - (qt + qtp - qtm);
        const double rs = -rds - (qs - qsb);
        // L1 mode: the right-hand side of each s_o (its rows have coefficient -1 on it, as
        // its bound row), folded into v_o's (eliminated per observation, see factorise).
        VectorXd rso(mb);
        if (l1_) {
          rso = -rdso - (qso - (Db.cwiseProduct(rpb) + rcb.cwiseQuotient(wb)));
          fold(rso, rX, rt);
          rX = rX.cwiseProduct(maskX_);
        }
        solve_normal(rX, rt, rs, dd.dX, dd.dt, dd.ds);
        // Iterative refinement against N applied as G^T D G (+ box terms): near the optimum D
        // spans ~20 orders of magnitude and the Schur solve alone loses the dual residual.
        for (int ref = 0; ref < opt_.refinement_steps; ++ref) {
          VectorXd eX, et;
          double es;
          apply_normal(Dr, DXp + DXm, Dtp + Dtm, Ds, dd.dX, dd.dt, dd.ds, eX, et, es);
          eX = (rX - eX).cwiseProduct(maskX_);
          et = rt - et;
          es = rs - es;
          const double rnorm =
              std::max({rX.lpNorm<Eigen::Infinity>(), rt.lpNorm<Eigen::Infinity>(), std::abs(rs)});
          const double enorm =
              std::max({eX.lpNorm<Eigen::Infinity>(), et.lpNorm<Eigen::Infinity>(), std::abs(es)});
          if (ref > 0 && enorm <= 1e-13 * (1.0 + rnorm)) break;  // accurate enough
          VectorXd cX, ct;
          double cs;
          solve_normal(eX, et, es, cX, ct, cs);
          dd.dX += cX;
          dd.dt += ct;
          dd.ds += cs;
        }
        VectorXd Gdy(nr_);
        std::vector<VecD> dv(m_);
        apply_G(dd.dX, dd.dt, dd.ds, dv, Gdy);
        if (l1_) {
          dd.dso = unfold(rso, dv);
          for (int o = 0; o < m_; ++o)
            for (int r = obs_start_[o]; r < obs_start_[o + 1]; ++r) Gdy[r] -= dd.dso[o];
          dd.dwb = -rpb + dd.dso;
          dd.dzb = (rcb - zb.cwiseProduct(dd.dwb)).cwiseQuotient(wb);
        }
        dd.dw = -rp - Gdy;
        dd.dwXp = (-rpXp - dd.dX).cwiseProduct(maskX_);
        dd.dwXm = (-rpXm + dd.dX).cwiseProduct(maskX_);
        dd.dwtp = -rptp - dd.dt;
        dd.dwtm = -rptm + dd.dt;
        dd.dws = -rps + dd.ds;
        dd.dl = (rc - lam.cwiseProduct(dd.dw)).cwiseQuotient(w);
        dd.dlXp = (rcXp - bx.lp.cwiseProduct(dd.dwXp)).cwiseQuotient(bx.wp).cwiseProduct(maskX_);
        dd.dlXm = (rcXm - bx.lm.cwiseProduct(dd.dwXm)).cwiseQuotient(bx.wm).cwiseProduct(maskX_);
        dd.dltp = (rctp - bt.lp.cwiseProduct(dd.dwtp)).cwiseQuotient(bt.wp);
        dd.dltm = (rctm - bt.lm.cwiseProduct(dd.dwtm)).cwiseQuotient(bt.wm);
        dd.dls = (rcs - ls * dd.dws) / ws;
        return dd;
      };
      auto max_steps = [&](const Dir& dd, double& ap, double& ad) {
        ap = ad = INFINITY;
        step_bound(w, dd.dw, ap);
        step_bound(bx.wp, dd.dwXp, ap);
        step_bound(bx.wm, dd.dwXm, ap);
        step_bound(bt.wp, dd.dwtp, ap);
        step_bound(bt.wm, dd.dwtm, ap);
        if (dd.dws < 0) ap = std::min(ap, -ws / dd.dws);
        step_bound(lam, dd.dl, ad);
        step_bound(bx.lp, dd.dlXp, ad);
        step_bound(bx.lm, dd.dlXm, ad);
        step_bound(bt.lp, dd.dltp, ad);
        step_bound(bt.lm, dd.dltm, ad);
        if (dd.dls < 0) ad = std::min(ad, -ls / dd.dls);
        if (l1_) {
          step_bound(wb, dd.dwb, ap);
          step_bound(zb, dd.dzb, ad);
        }
      };
      // Predictor (affine scaling): rc = -w lam.
      const Dir aff = direction(-w.cwiseProduct(lam), -bx.wp.cwiseProduct(bx.lp),
                                -bx.wm.cwiseProduct(bx.lm), -bt.wp.cwiseProduct(bt.lp),
                                -bt.wm.cwiseProduct(bt.lm), -ws * ls, -wb.cwiseProduct(zb));
      double ap, ad;
      max_steps(aff, ap, ad);
      ap = std::min(ap, 1.0);
      ad = std::min(ad, 1.0);
      const double comp_aff = (l1_ ? (wb + ap * aff.dwb).dot(zb + ad * aff.dzb) : 0.0) +
                              (w + ap * aff.dw).dot(lam + ad * aff.dl) +
                              (bx.wp + ap * aff.dwXp).dot(bx.lp + ad * aff.dlXp) +
                              (bx.wm + ap * aff.dwXm).dot(bx.lm + ad * aff.dlXm) +
                              (bt.wp + ap * aff.dwtp).dot(bt.lp + ad * aff.dltp) +
                              (bt.wm + ap * aff.dwtm).dot(bt.lm + ad * aff.dltm) +
                              (ws + ap * aff.dws) * (ls + ad * aff.dls);
      const double sigma = std::pow(std::max(comp_aff, 0.0) / comp, 3);
      const double sm = sigma * mu;
      // Corrector: rc = -w lam - dw_aff dl_aff + sigma mu.
      const Dir dir =
          direction((-w.cwiseProduct(lam) - aff.dw.cwiseProduct(aff.dl)).array() + sm,
                    ((-bx.wp.cwiseProduct(bx.lp) - aff.dwXp.cwiseProduct(aff.dlXp)).array() + sm)
                        .matrix()
                        .cwiseProduct(maskX_),
                    ((-bx.wm.cwiseProduct(bx.lm) - aff.dwXm.cwiseProduct(aff.dlXm)).array() + sm)
                        .matrix()
                        .cwiseProduct(maskX_),
                    (-bt.wp.cwiseProduct(bt.lp) - aff.dwtp.cwiseProduct(aff.dltp)).array() + sm,
                    (-bt.wm.cwiseProduct(bt.lm) - aff.dwtm.cwiseProduct(aff.dltm)).array() + sm,
                    -ws * ls - aff.dws * aff.dls + sm,
                    l1_ ? VectorXd((-wb.cwiseProduct(zb) - aff.dwb.cwiseProduct(aff.dzb)).array() +
                                   sm)
                        : VectorXd());
      max_steps(dir, ap, ad);
      ap = std::min(1.0, 0.995 * ap);
      ad = std::min(1.0, 0.995 * ad);
      ap = ad = std::min(ap, ad);  // one step length: separate ones stalled the dual here
      if (opt_.verbose)
        std::fprintf(stderr,
                     "it %d mu %.3g rp %.3g rd %.3g gap %.3g s %.9g sigma %.3g ap %.3g ad %.3g\n",
                     it, mu, rp_norm, rd_norm, gap, s, sigma, ap, ad);
      X += ap * dir.dX;
      t += ap * dir.dt;
      s += ap * dir.ds;
      w += ap * dir.dw;
      bx.wp += ap * dir.dwXp;
      bx.wm += ap * dir.dwXm;
      bt.wp += ap * dir.dwtp;
      bt.wm += ap * dir.dwtm;
      ws += ap * dir.dws;
      lam += ad * dir.dl;
      bx.lp += ad * dir.dlXp;
      bx.lm += ad * dir.dlXm;
      bt.lp += ad * dir.dltp;
      bt.lm += ad * dir.dltm;
      ls += ad * dir.dls;
      if (l1_) {
        so += ap * dir.dso;
        wb += ap * dir.dwb;
        zb += ad * dir.dzb;
      }
      // The eliminated gauge coordinates carry no box rows: keep their slacks inert.
      for (int k = 0; k < 3; ++k) {
        bx.wp[3 * data_.gauge + k] = bx.wm[3 * data_.gauge + k] = U_;
      }
    }
    res.iterations = std::min(it, opt_.max_iterations);
    X = bX;
    t = bt_;
    s = bs;
    lam = blam;
    so = bso;
    rp_norm = b_rp;
    rd_norm = b_rd;
    gap = b_gap;
    X.segment<3>(3 * data_.gauge).setZero();
    res.X.assign(X.data(), X.data() + X.size());
    res.t.assign(t.data(), t.data() + t.size());
    res.s = l1_ ? so.sum() : s;  // L1 mode: the L1 objective (the inert s is -1)
    if (l1_) res.slack_obs.assign(so.data(), so.data() + so.size());
    res.lam_obs.assign(m_, 0.0);
    for (int o = 0; o < m_; ++o)
      for (int r = obs_start_[o]; r < obs_start_[o + 1]; ++r) res.lam_obs[o] += lam[r];
    res.lower_bound = lower_bound;
    res.sparse_schur = sparse_ != nullptr;
    res.point_schur = point_schur_;
    res.primal_residual = rp_norm;
    res.dual_residual = rd_norm;
    res.gap = gap;
    return res;
  }

 private:
  // Mehrotra's starting point (Nocedal & Wright, Sec. 14.2, adapted to the inequality form):
  // y0 = argmin |G y - h| and lam0 = argmin |lam| s.t. G^T lam = -c (both through
  // N = G^T G, one factorisation), then w = h - G y0 and lam0 shifted to be positive and
  // balanced.
  // L1 mode: the same with s_o among the unknowns (its bound row -s_o <= 0 has weight 1 in N).
  bool mehrotra_start(VectorXd& X, VectorXd& t, double& s, VectorXd& w, VectorXd& lam, BoxPair& bx,
                      BoxPair& bt, double& ws, double& ls, VectorXd& so, VectorXd& wb,
                      VectorXd& zb) {
    const VectorXd ones = VectorXd::Ones(nr_);
    const int mb = l1_ ? m_ : 0;
    if (!factorise(ones, 2.0 * maskX_, VectorXd::Constant(D * ni_, 2.0), 1.0, VectorXd::Ones(mb)))
      return false;
    // y0: N y0 = G^T h (the box rows' +U and -U cancel; the slack bound row gives -1 on s).
    VectorXd hX, ht, hso(mb);
    const VectorXd hv = Eigen::Map<const VectorXd>(h_.data(), nr_);
    const double hs = apply_GT(hv, hX, ht, l1_ ? &hso : nullptr) - 1.0;
    double s0;
    std::vector<VecD> v(m_);
    if (l1_) fold(hso, hX, ht);
    solve_normal(hX.cwiseProduct(maskX_), ht, hs, X, t, s0);
    s = s0;
    VectorXd Gy(nr_);
    if (l1_) {
      apply_G(X, t, s, v, Gy);
      so = unfold(hso, v);
    }
    apply_G(X, t, s, v, Gy, l1_ ? &so : nullptr);
    w = hv - Gy;
    wb = so;
    bx.wp = (VectorXd::Constant(3 * nj_, U_) - X);
    bx.wm = (VectorXd::Constant(3 * nj_, U_) + X);
    bt.wp = VectorXd::Constant(D * ni_, U_) - t;
    bt.wm = VectorXd::Constant(D * ni_, U_) + t;
    ws = 1.0 + s;
    // lam0 = -G z with N z = c = e_s.
    VectorXd zX = VectorXd::Zero(3 * nj_), zt = VectorXd::Zero(D * ni_), zso = VectorXd::Ones(mb);
    double zs;
    VectorXd cX = zX, ct = zt;
    if (l1_) fold(zso, cX, ct);  // the cost is 1 on each s_o too
    solve_normal(cX.cwiseProduct(maskX_), ct, 1.0, zX, zt, zs);
    VectorXd Gz(nr_);
    if (l1_) {
      apply_G(zX, zt, zs, v, Gz);
      zso = unfold(zso, v);
    }
    apply_G(zX, zt, zs, v, Gz, l1_ ? &zso : nullptr);
    lam = -Gz;
    zb = zso;  // the bound row -s_o <= 0: multiplier -(-z_o)
    bx.lp = -zX;
    bx.lm = zX;
    bt.lp = -zt;
    bt.lm = zt;
    ls = zs;
    // Shifts: every slack and multiplier positive, then balanced complementarity. (The gauge
    // point's box entries are exactly U and 0 here: they never set the minimum below 0.)
    const double mw = std::min({w.minCoeff(), bx.wp.minCoeff(), bx.wm.minCoeff(), bt.wp.minCoeff(),
                                bt.wm.minCoeff(), ws, l1_ ? wb.minCoeff() : 0.0, 0.0});
    const double ml =
        std::min({lam.minCoeff(), bx.lp.minCoeff(), bx.lm.minCoeff(), bt.lp.minCoeff(),
                  bt.lm.minCoeff(), ls, l1_ ? zb.minCoeff() : 0.0, 0.0});
    const double dw = std::max(-1.5 * mw, 0.0) + 1e-8, dl = std::max(-1.5 * ml, 0.0) + 1e-8;
    w.array() += dw;
    bx.wp.array() += dw;
    bx.wm.array() += dw;
    bt.wp.array() += dw;
    bt.wm.array() += dw;
    ws += dw;
    wb.array() += dw;
    zb.array() += dl;
    lam.array() += dl;
    bx.lp.array() += dl;
    bx.lm.array() += dl;
    bt.lp.array() += dl;
    bt.lm.array() += dl;
    ls += dl;
    bx.lp = bx.lp.cwiseProduct(maskX_);
    bx.lm = bx.lm.cwiseProduct(maskX_);
    const double wl = w.dot(lam) + bx.wp.dot(bx.lp) + bx.wm.dot(bx.lm) + bt.wp.dot(bt.lp) +
                      bt.wm.dot(bt.lm) + ws * ls + wb.dot(zb);
    const double sum_w =
        w.sum() + bx.wp.dot(maskX_) + bx.wm.dot(maskX_) + bt.wp.sum() + bt.wm.sum() + ws + wb.sum();
    const double sum_l =
        lam.sum() + bx.lp.sum() + bx.lm.sum() + bt.lp.sum() + bt.lm.sum() + ls + zb.sum();
    const double dw2 = 0.5 * wl / sum_l, dl2 = 0.5 * wl / sum_w;
    w.array() += dw2;
    bx.wp.array() += dw2;
    bx.wm.array() += dw2;
    bt.wp.array() += dw2;
    bt.wm.array() += dw2;
    ws += dw2;
    wb.array() += dw2;
    zb.array() += dl2;
    lam.array() += dl2;
    bx.lp = (bx.lp.array() + dl2).matrix().cwiseProduct(maskX_);
    bx.lm = (bx.lm.array() + dl2).matrix().cwiseProduct(maskX_);
    bt.lp.array() += dl2;
    bt.lm.array() += dl2;
    ls += dl2;
    for (int k = 0; k < 3; ++k) bx.wp[3 * data_.gauge + k] = bx.wm[3 * data_.gauge + k] = U_;
    return w.allFinite() && lam.allFinite() && wb.allFinite() && zb.allFinite();
  }

  // The dense Schur complement on the points (cameras eliminated) against the dense one on the
  // cameras, by the flops of their rank update and Cholesky: cheaper where there are fewer point
  // unknowns than camera unknowns (video: hundreds of frames tracking tens of points), if its
  // stacked coupling fits.
  bool point_schur_cheaper() const {
    const double np = 3.0 * nj_ + 1, nc = static_cast<double>(nu_);
    if (np * D * ni_ > kMaxDenseCoupling) return false;
    const double on_points = np * np * np / 3.0 + D * ni_ * np * np;
    const double update = std::min(3.0 * nj_ * nc * nc, kStackedFlopAdvantage * pair_loop_flops());
    return on_points < nc * nc * nc / 3.0 + update;
  }

  // Flops of the pair loop of the dense camera Schur complement: a (D x 3)(3 x D) block per pair
  // of observations of each track (see factorise).
  double pair_loop_flops() const {
    double pairs = 0.0;
    for (int j = 0; j < nj_; ++j) {
      const double len = pt_start_[j + 1] - pt_start_[j];
      pairs += len * (len + 1.0) / 2.0;
    }
    return pairs * 6.0 * D * D;
  }

  // The stacked rank update where it fits and beats the pair loop (kStackedFlopAdvantage).
  bool stacked_update_cheaper() const {
    if (3.0 * nj_ * nu_ > kMaxDenseCoupling) return false;
    return 3.0 * nj_ * nu_ * nu_ < kStackedFlopAdvantage * pair_loop_flops();
  }

  // Dense or sparse camera Schur complement (IpmOptions::schur). The sparse pattern: the camera
  // pairs of the observation pairs of each track (the gauge point is eliminated exactly and
  // couples nothing); pair_block_ holds their block ids in the order factorise() visits them.
  void choose_schur() {
    const int ncu = D * ni_;
    stacked_ = stacked_update_cheaper();
    if (opt_.schur == 3 || (opt_.schur == 0 && point_schur_cheaper())) {
      point_schur_ = true;
      return;
    }
    if (opt_.schur == 1 || (opt_.schur == 0 && ncu < kMinSparseCameraUnknowns)) return;
    std::vector<int64_t> keys;
    for (int j = 0; j < nj_; ++j) {
      if (j == data_.gauge) continue;
      for (int p = pt_start_[j]; p < pt_start_[j + 1]; ++p)
        for (int q = p + 1; q < pt_start_[j + 1]; ++q) {
          const int64_t ia = data_.cam[pt_obs_[p]], ib = data_.cam[pt_obs_[q]];
          keys.push_back(std::max(ia, ib) * ni_ + std::min(ia, ib));
        }
    }
    auto schur = std::make_unique<SparseCameraSchur>(D, ni_, std::move(keys));
    if (opt_.schur == 0 && ncu <= kMaxDenseCameraUnknowns) {
      const double n = nu_;
      const double dense =
          n * n * n / 3.0 + (3.0 * nj_ * n <= kMaxDenseCoupling ? 3.0 * nj_ * n * n : 0.0);
      if (kSparseFlopPenalty * schur->factor_flops() >= dense) return;
    }
    pair_block_.clear();
    for (int j = 0; j < nj_; ++j) {
      if (j == data_.gauge) continue;
      for (int p = pt_start_[j]; p < pt_start_[j + 1]; ++p)
        for (int q = p; q < pt_start_[j + 1]; ++q) {
          const int ia = static_cast<int>(data_.cam[pt_obs_[p]]);
          const int ib = static_cast<int>(data_.cam[pt_obs_[q]]);
          pair_block_.push_back(schur->block_id(std::max(ia, ib), std::min(ia, ib)));
        }
    }
    sparse_ = std::move(schur);
  }

  static void step_bound(const VectorXd& x, const VectorXd& dx, double& alpha) {
    for (Eigen::Index k = 0; k < x.size(); ++k)
      if (dx[k] < 0) alpha = std::min(alpha, -x[k] / dx[k]);
  }

  // Gy = G y (rows), also v per observation; so: the L1 mode's s_o (coefficient -1 in every row
  // of observation o), or none.
  void apply_G(const VectorXd& X, const VectorXd& t, double s, std::vector<VecD>& v, VectorXd& Gy,
               const VectorXd* so = nullptr) const {
    for (int o = 0; o < m_; ++o) {
      v[o] = R_[o] * X.segment<3>(3 * data_.pt[o]) + t.template segment<D>(D * data_.cam[o]);
      const double so_o = so ? (*so)[o] : 0.0;
      for (int r = obs_start_[o]; r < obs_start_[o + 1]; ++r)
        Gy[r] = g_[r].dot(v[o]) + sc_[r] * s - so_o;
    }
  }

  // (gX, gt) = G^T lam on X and t (no box rows); returns the s component; gso: the s_o
  // components of the L1 mode (-sum of the observation's row entries of lam), or none.
  double apply_GT(const VectorXd& lam, VectorXd& gX, VectorXd& gt, VectorXd* gso = nullptr) const {
    gX.setZero(3 * nj_);
    gt.setZero(D * ni_);
    double gs = 0.0;
    if (gso) gso->setZero(m_);
    for (int o = 0; o < m_; ++o) {
      VecD u = VecD::Zero();
      for (int r = obs_start_[o]; r < obs_start_[o + 1]; ++r) {
        u += lam[r] * g_[r];
        gs += sc_[r] * lam[r];
        if (gso) (*gso)[o] -= lam[r];
      }
      gX.segment<3>(3 * data_.pt[o]) += R_[o].transpose() * u;
      gt.template segment<D>(D * data_.cam[o]) += u;
    }
    return gs;
  }

  // (oX, ot, os) = N (dX, dt, ds) with N = G^T diag(Dr) G + diag(box) + Ds e_s e_s^T.
  void apply_normal(const VectorXd& Dr, const VectorXd& boxX, const VectorXd& boxt, double Ds,
                    const VectorXd& dX, const VectorXd& dt, double ds, VectorXd& oX, VectorXd& ot,
                    double& os) const {
    VectorXd Gd(nr_);
    std::vector<VecD> v(m_);
    apply_G(dX, dt, ds, v, Gd);
    Gd = Gd.cwiseProduct(Dr);
    os = apply_GT(Gd, oX, ot) + Ds * ds;
    if (l1_) {
      // The reduced operator of the L1 mode: minus e_o e_o^T / a_o on each v_o.
      for (int o = 0; o < m_; ++o) {
        const VecD u = e1_[o] * (e1_[o].dot(v[o]) / a1_[o]);
        oX.segment<3>(3 * data_.pt[o]) -= R_[o].transpose() * u;
        ot.template segment<D>(D * data_.cam[o]) -= u;
      }
    }
    oX = (oX + boxX.cwiseProduct(dX)).cwiseProduct(maskX_);
    ot += boxt.cwiseProduct(dt);
  }

  // The Newton system of observation o in v_o (Q_o = sum_r D_r g_r g_r^T, the L1 mode's s_o
  // eliminated, see factorise) and its coupling e_o = sum_r D_r sc_r g_r with the common s.
  void observation_block(int o, const VectorXd& Dr, const VectorXd& Db, MatD& Q, VecD& eo) {
    Q.setZero();
    eo.setZero();
    for (int r = obs_start_[o]; r < obs_start_[o + 1]; ++r) {
      Q.noalias() += Dr[r] * g_[r] * g_[r].transpose();
      eo += (Dr[r] * sc_[r]) * g_[r];
    }
    if (l1_) {
      VecD el = VecD::Zero();
      double ao = Db[o];
      for (int r = obs_start_[o]; r < obs_start_[o + 1]; ++r) {
        el += Dr[r] * g_[r];
        ao += Dr[r];
      }
      Q.noalias() -= el * (el.transpose() / ao);
      e1_[o] = el;
      a1_[o] = ao;
    }
  }

  // The other elimination order, for scenes with more camera than point unknowns: the cameras'
  // D x D blocks T_i (no camera-camera coupling: each row involves one camera) are eliminated,
  // leaving the dense system on (X, s) of 3J + 1 unknowns,
  //   S_P = [N_XX N_Xs; N_sX N_ss] - sum_i C_i^T T_i^{-1} C_i,   C_i = [N_{t_i X}, N_{t_i s}],
  // one symmetric rank update of the stacked L_i^{-1} C_i (T_i = L_i L_i^T). The gauge point's
  // rows are decoupled (R_o = 0 on its observations) and kept as identity (dX = 0 there).
  bool factorise_points(const VectorXd& Dr, const VectorXd& boxX, const VectorXd& boxt, double Ds,
                        const VectorXd& Db) {
    const int np = 3 * nj_ + 1;
    P_.resize(m_);
    Tinv_.resize(ni_);
    ci_.resize(ni_);
    std::vector<MatD> T(ni_, MatD::Zero());
    std::fill(ci_.begin(), ci_.end(), VecD::Zero());
    S_.setZero(np, np);
    double Nss = Ds;
    for (int r = 0; r < nr_; ++r) Nss += Dr[r] * sc_[r] * sc_[r];
    for (int o = 0; o < m_; ++o) {
      MatD Q;
      VecD eo;
      observation_block(o, Dr, Db, Q, eo);
      const int i = static_cast<int>(data_.cam[o]), j = static_cast<int>(data_.pt[o]);
      T[i] += Q;
      ci_[i] += eo;
      P_[o] = R_[o].transpose() * Q;  // N_{X_j t_i}
      S_.template block<3, 3>(3 * j, 3 * j) += P_[o] * R_[o];
      S_.template block<1, 3>(np - 1, 3 * j) += (R_[o].transpose() * eo).transpose();  // lower
    }
    for (int j = 0; j < nj_; ++j)
      S_.template block<3, 3>(3 * j, 3 * j).diagonal() += boxX.segment<3>(3 * j);
    S_.template block<3, 3>(3 * data_.gauge, 3 * data_.gauge).setIdentity();
    S_(np - 1, np - 1) = Nss;
    W_.setZero(D * ni_, np);
    std::vector<Eigen::LLT<MatD>> Lt(ni_);
    for (int i = 0; i < ni_; ++i) {
      T[i].diagonal() += boxt.template segment<D>(D * i);
      Lt[i].compute(T[i]);
      if (Lt[i].info() != Eigen::Success) return false;
      Tinv_[i] = Lt[i].solve(MatD::Identity());
      W_.template block<D, 1>(D * i, np - 1) = Lt[i].matrixL().solve(ci_[i]);
    }
    for (int o = 0; o < m_; ++o) {
      const int i = static_cast<int>(data_.cam[o]), j = static_cast<int>(data_.pt[o]);
      W_.template block<D, 3>(D * i, 3 * j) += Lt[i].matrixL().solve(P_[o].transpose());
    }
    S_.template selfadjointView<Eigen::Lower>().rankUpdate(W_.transpose(), -1.0);
    S_.template triangularView<Eigen::StrictlyUpper>() = S_.transpose();
    return factorise_dense();
  }

  // Cholesky of the dense S_, with the diagonal regularisation retry.
  bool factorise_dense() {
    // Near the optimum D spans many orders of magnitude and S can lose definiteness in
    // floating point: retry with a growing diagonal regularisation (relative to diag(S)).
    llt_.compute(S_);
    const double scale = std::max(S_.diagonal().cwiseAbs().maxCoeff(), 1e-300);
    for (double delta = 1e-14; llt_.info() != Eigen::Success && delta <= 1e-6; delta *= 100) {
      MatrixXd Sr = S_;
      Sr.diagonal().array() += delta * scale;
      llt_.compute(Sr);
    }
    return llt_.info() == Eigen::Success;
  }

  // solve_normal on the point Schur complement: y_i = T_i^{-1} rt_i, then
  // S_P (dX, ds) = (rX - sum_o P_o y_i(o), rs - sum_i c_i^T y_i), dt_i = y_i - T_i^{-1} (sum over
  // its observations of P_o^T dX_j + c_i ds).
  void solve_points(const VectorXd& rX, const VectorXd& rt, double rs, VectorXd& dX, VectorXd& dt,
                    double& ds) const {
    const int np = 3 * nj_ + 1;
    std::vector<VecD> y(ni_);
    VectorXd ru(np);
    ru.head(3 * nj_) = rX;
    ru[np - 1] = rs;
    for (int i = 0; i < ni_; ++i) {
      y[i] = Tinv_[i] * rt.template segment<D>(D * i);
      ru[np - 1] -= ci_[i].dot(y[i]);
    }
    for (int o = 0; o < m_; ++o) ru.template segment<3>(3 * data_.pt[o]) -= P_[o] * y[data_.cam[o]];
    ru.template segment<3>(3 * data_.gauge).setZero();
    const VectorXd du = llt_.solve(ru);
    dX = du.head(3 * nj_);
    dX.segment<3>(3 * data_.gauge).setZero();
    ds = du[np - 1];
    std::vector<VecD> acc(ni_);
    for (int i = 0; i < ni_; ++i) acc[i] = ci_[i] * ds;
    for (int o = 0; o < m_; ++o)
      acc[data_.cam[o]] += P_[o].transpose() * dX.segment<3>(3 * data_.pt[o]);
    dt.resize(D * ni_);
    for (int i = 0; i < ni_; ++i) dt.template segment<D>(D * i) = y[i] - Tinv_[i] * acc[i];
  }

  // Builds the Schur complement of the points and factorises it.
  // L1 mode: Db holds the weights of the bound rows -s_o <= 0. The Newton system in (v_o, s_o)
  // of one observation is [[Q_o, -e_o], [-e_o^T, a_o]] (e_o = sum_r D_r g_r, a_o = sum_r D_r +
  // Db_o); s_o only appears there, so it is eliminated first: Q_o - e_o e_o^T / a_o, the right-
  // hand sides folded by fold() and s_o recovered by unfold().
  bool factorise(const VectorXd& Dr, const VectorXd& boxX, const VectorXd& boxt, double Ds,
                 const VectorXd& Db) {
    if (l1_) {
      e1_.resize(m_);
      a1_.resize(m_);
    }
    if (point_schur_) return factorise_points(Dr, boxX, boxt, Ds, Db);
    P_.resize(m_);
    K_.resize(m_);
    Minv_.resize(nj_);
    kj_.resize(nj_);
    const bool sparse = sparse_ != nullptr;
    if (sparse) {
      sparse_->set_zero();
      border_.setZero(D * ni_);
    } else {
      S_.setZero(nu_, nu_);
    }
    std::vector<VecD> e(m_);
    for (int o = 0; o < m_; ++o) {
      MatD Q;
      VecD eo;
      observation_block(o, Dr, Db, Q, eo);
      const int i = static_cast<int>(data_.cam[o]);
      if (sparse) {
        Eigen::Map<MatD>(sparse_->block(sparse_->diagonal_block(i))) += Q;
        border_.template segment<D>(D * i) += eo;
      } else {
        S_.template block<D, D>(D * i, D * i) += Q;
        S_.template block<D, 1>(D * i, nu_ - 1) += eo;
      }
      P_[o] = R_[o].transpose() * Q;  // N_{X_j t_i} (3 x D)
      e[o] = eo;
    }
    double Nss = Ds;
    for (int r = 0; r < nr_; ++r) Nss += Dr[r] * sc_[r] * sc_[r];
    for (int i = 0; i < ni_; ++i)
      for (int a = 0; a < D; ++a) {
        if (sparse)
          sparse_->block(sparse_->diagonal_block(i))[a * D + a] += boxt[D * i + a];
        else
          S_(D * i + a, D * i + a) += boxt[D * i + a];
      }
    if (!sparse) S_(nu_ - 1, nu_ - 1) = Nss;
    // Two ways to subtract sum_j C_j^T Minv_j C_j: with M_j = L_j L_j^T and
    // W_j = L_j^{-1} C_j (3 rows per point), it is W^T W for the stacked W (3J x (dI+1)),
    // one symmetric rank update (vectorised GEMM) where W fits in memory and its flops beat the
    // other way (stacked_update_cheaper); otherwise a loop over the pairs of observations of
    // each track (sum of squared track lengths blocks).
    const bool dense = !sparse && stacked_;
    size_t pair = 0;
    if (dense) {
      for (int k = 0; k < nu_ - 1; ++k) S_(nu_ - 1, k) = S_(k, nu_ - 1);
      W_.setZero(3 * nj_, nu_);
    }
    for (int j = 0; j < nj_; ++j) {
      Matrix3d M = Matrix3d::Zero();
      Vector3d cj = Vector3d::Zero();
      for (int p = pt_start_[j]; p < pt_start_[j + 1]; ++p) {
        const int o = pt_obs_[p];
        M.noalias() += P_[o] * R_[o];
        cj.noalias() += R_[o].transpose() * e[o];
      }
      if (j == data_.gauge) {
        Minv_[j].setZero();
        kj_[j].setZero();
        for (int p = pt_start_[j]; p < pt_start_[j + 1]; ++p) K_[pt_obs_[p]].setZero();
        continue;
      }
      M.diagonal() += boxX.segment<3>(3 * j);
      Minv_[j] = M.inverse();
      kj_[j] = Minv_[j] * cj;
      for (int p = pt_start_[j]; p < pt_start_[j + 1]; ++p) {
        const int o = pt_obs_[p];
        K_[o] = Minv_[j] * P_[o];
      }
      if (dense) {
        const Eigen::LLT<Matrix3d> Lm(M);
        for (int p = pt_start_[j]; p < pt_start_[j + 1]; ++p) {
          const int o = pt_obs_[p];
          W_.template block<3, D>(3 * j, D * data_.cam[o]) += Lm.matrixL().solve(P_[o]);
        }
        W_.template block<3, 1>(3 * j, nu_ - 1) = Lm.matrixL().solve(cj);
        continue;
      }
      if (sparse) {
        // The same subtraction into the blocks (hi, lo) of the sparse pattern and the border.
        for (int p = pt_start_[j]; p < pt_start_[j + 1]; ++p) {
          const int a = pt_obs_[p];
          const int ia = static_cast<int>(data_.cam[a]);
          border_.template segment<D>(D * ia) -= P_[a].transpose() * kj_[j];
          for (int q = p; q < pt_start_[j + 1]; ++q) {
            const int b = pt_obs_[q];
            const int ib = static_cast<int>(data_.cam[b]);
            const MatD blk = P_[a].transpose() * K_[b];  // its (ia, ib) block
            Eigen::Map<MatD> out(sparse_->block(pair_block_[pair++]));
            if (ia == ib)
              out -= q == p ? blk : MatD(blk + blk.transpose());
            else if (ia > ib)
              out -= blk;
            else
              out -= blk.transpose();
          }
        }
        Nss -= cj.dot(kj_[j]);
        continue;
      }
      // S -= C_j^T Minv_j C_j over the pairs of the track (and the s row / column).
      for (int p = pt_start_[j]; p < pt_start_[j + 1]; ++p) {
        const int a = pt_obs_[p];
        const int ia = static_cast<int>(data_.cam[a]);
        S_.template block<D, 1>(D * ia, nu_ - 1) -= P_[a].transpose() * kj_[j];
        for (int q = p; q < pt_start_[j + 1]; ++q) {
          const int b = pt_obs_[q];
          const int ib = static_cast<int>(data_.cam[b]);
          const MatD blk = P_[a].transpose() * K_[b];
          S_.template block<D, D>(D * ia, D * ib) -= blk;
          if (q != p) S_.template block<D, D>(D * ib, D * ia) -= blk.transpose();
        }
      }
      S_(nu_ - 1, nu_ - 1) -= cj.dot(kj_[j]);
    }
    if (sparse) return sparse_->factorise(border_, Nss);
    if (dense) {
      S_.template selfadjointView<Eigen::Lower>().rankUpdate(W_.transpose(), -1.0);
      S_.template triangularView<Eigen::StrictlyUpper>() = S_.transpose();
    } else {
      // Mirror the s column into the s row.
      for (int k = 0; k < nu_ - 1; ++k) S_(nu_ - 1, k) = S_(k, nu_ - 1);
    }
    return factorise_dense();
  }

  // L1 mode: right-hand sides rso of the s_o folded into those of X and t (+ e_o rso_o / a_o on
  // v_o), and s_o recovered from the solved v_o (dv): s_o = (rso_o + e_o^T dv_o) / a_o.
  void fold(const VectorXd& rso, VectorXd& rX, VectorXd& rt) const {
    for (int o = 0; o < m_; ++o) {
      const VecD u = e1_[o] * (rso[o] / a1_[o]);
      rX.segment<3>(3 * data_.pt[o]) += R_[o].transpose() * u;
      rt.template segment<D>(D * data_.cam[o]) += u;
    }
  }
  VectorXd unfold(const VectorXd& rso, const std::vector<VecD>& dv) const {
    VectorXd dso(m_);
    for (int o = 0; o < m_; ++o) dso[o] = (rso[o] + e1_[o].dot(dv[o])) / a1_[o];
    return dso;
  }

  void solve_normal(const VectorXd& rX, const VectorXd& rt, double rs, VectorXd& dX, VectorXd& dt,
                    double& ds) const {
    if (point_schur_) return solve_points(rX, rt, rs, dX, dt, ds);
    VectorXd ru(nu_);
    ru.head(D * ni_) = rt;
    ru[nu_ - 1] = rs;
    std::vector<Vector3d> Mr(nj_);
    for (int j = 0; j < nj_; ++j) {
      Mr[j] = Minv_[j] * rX.segment<3>(3 * j);
      ru[nu_ - 1] -= kj_[j].dot(rX.segment<3>(3 * j));
      for (int p = pt_start_[j]; p < pt_start_[j + 1]; ++p) {
        const int o = pt_obs_[p];
        ru.template segment<D>(D * data_.cam[o]) -= P_[o].transpose() * Mr[j];
      }
    }
    VectorXd du;
    if (sparse_) {
      du = ru;
      sparse_->solve(du);
    } else {
      du = llt_.solve(ru);
    }
    dt = du.head(D * ni_);
    ds = du[nu_ - 1];
    dX.resize(3 * nj_);
    for (int j = 0; j < nj_; ++j) {
      Vector3d x = Mr[j] - kj_[j] * ds;
      for (int p = pt_start_[j]; p < pt_start_[j + 1]; ++p) {
        const int o = pt_obs_[p];
        x -= K_[o] * du.template segment<D>(D * data_.cam[o]);
      }
      dX.segment<3>(3 * j) = x;
    }
    dX.segment<3>(3 * data_.gauge).setZero();
  }

  const KnownRotationLPData& data_;
  IpmOptions opt_;
  bool l1_ = false;
  std::vector<VecD> e1_;    // L1 mode, per observation: e_o of the last factorisation
  std::vector<double> a1_;  // and a_o
  int m_ = 0, ni_ = 0, nj_ = 0, nu_ = 0, nr_ = 0;
  double U_ = 1e3;
  std::vector<MatD3> R_;
  std::vector<VecD> g_;
  std::vector<double> sc_, h_;
  std::vector<int> obs_start_, pt_start_, pt_obs_;
  VectorXd maskX_;
  // factorisation state
  std::vector<Mat3D> P_, K_;
  std::vector<Matrix3d> Minv_;
  std::vector<Vector3d> kj_;
  MatrixXd S_, W_;
  Eigen::LLT<MatrixXd> llt_;
  // sparse camera Schur complement (null: dense), its block id per track pair, the s border
  std::unique_ptr<SparseCameraSchur> sparse_;
  std::vector<int> pair_block_;
  bool stacked_ = false;  // dense camera Schur complement: stacked rank update (else pair loop)
  VectorXd border_;
  // point Schur complement (cameras eliminated): T_i^{-1} and N_{t_i s} per camera
  bool point_schur_ = false;
  std::vector<MatD> Tinv_;
  std::vector<VecD> ci_;
};

}  // namespace

IpmResult solve_known_rotation_lp(const KnownRotationLPData& data, const double* c,
                                  const uint8_t* void_obs, const IpmOptions& options) {
  const size_t m = data.cam.size();
  if (data.pt.size() != m || data.Rd.size() != m * data.d * 3 ||
      data.A.size() != m * data.nc * data.d || data.B.size() != data.A.size() ||
      data.H.size() != m * data.d)
    throw std::invalid_argument("known-rotation LP: inconsistent array sizes");
  if (data.gauge < 0 || data.gauge >= data.num_points)
    throw std::invalid_argument("known-rotation LP: gauge point out of range");
  for (size_t o = 0; o < m; ++o)
    if (data.cam[o] < 0 || data.cam[o] >= data.num_cameras || data.pt[o] < 0 ||
        data.pt[o] >= data.num_points)
      throw std::invalid_argument("known-rotation LP: observation index out of range");
  if (!data.cheir_rhs.empty() &&
      (data.cheir_rhs.size() != m ||
       !std::all_of(data.cheir_rhs.begin(), data.cheir_rhs.end(), [](double b) { return b > 0; })))
    throw std::invalid_argument("known-rotation LP: cheir_rhs must hold m values > 0");
  if (data.d == 2) return Solver<2>(data, c, void_obs, options).run();
  if (data.d == 3) return Solver<3>(data, c, void_obs, options).run();
  throw std::invalid_argument("known-rotation LP: d must be 2 or 3");
}

}  // namespace radsfm::lp
