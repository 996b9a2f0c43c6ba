#include "robust/estimators/absolute_pose_radial.h"

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <utility>

#include "solvers/p5p_radial_1d.h"
#include "solvers/rational_model.h"
#include "solvers/rational_model_fixed.h"
#include "solvers/rational_models.h"

namespace radsfm::robust {

using radial::Points2D;
using radial::Points3D;
using radial::RadialCamera;
using radial::RadialModel;
using radial::RadialPose1D;

namespace {

// Columns 0-6 of the Jacobian of x = f S(|p|) p, p = (Y + t)_{12} / (Y + t)_3, Y = R X: the left
// rotation update R <- exp([dw]x) R (dXc/ddw = -[Y]x), the translation (dXc/dt = I) and f.
// Shared by the generic and the fixed-size Levenberg-Marquardt normal equations.
template <typename JMat>
inline void pose_focal_jacobian(double f, double S, double dS, const Eigen::Vector2d& p, double r,
                                double iz, const Eigen::Vector3d& Y, JMat& J) {
  // dx/dp = f (S I + (S_r / r) p p^T)
  Eigen::Matrix2d dxdp = f * S * Eigen::Matrix2d::Identity();
  if (r > 1e-12) dxdp += (f * dS / r) * (p * p.transpose());
  Eigen::Matrix<double, 2, 3> dpdX;
  dpdX << iz, 0, -p(0) * iz, 0, iz, -p(1) * iz;
  const Eigen::Matrix<double, 2, 3> dxdX = dxdp * dpdX;
  Eigen::Matrix3d Yx;
  Yx << 0, -Y(2), Y(1), Y(2), 0, -Y(0), -Y(1), Y(0), 0;
  J.template block<2, 3>(0, 0) = -dxdX * Yx;
  J.template block<2, 3>(0, 3) = dxdX;
  J.col(6) = S * p;
}

template <RadialModel M, int NP, int ND>
struct ModelTag {
  static constexpr RadialModel kModel = M;
  static constexpr int kNp = NP, kNd = ND;
  using Camera = radial::FixedRadialCamera<M, NP, ND>;
};

// Calls fn(ModelTag<...>{}) for the model kRationalModels[id] (id in [0, kNumRationalModels)).
template <int I = 0, class Fn>
decltype(auto) dispatch_model(int id, Fn&& fn) {
  constexpr const radial::RationalModelInfo& m = radial::kRationalModels[I];
  using Tag = ModelTag<m.kind, m.np, m.nd>;
  if constexpr (I + 1 == radial::kNumRationalModels) {
    return fn(Tag{});
  } else {
    if (id == I) return fn(Tag{});
    return dispatch_model<I + 1>(id, std::forward<Fn>(fn));
  }
}

// project_world_point behind the interface of FixedRadialCamera (models outside the catalogue).
struct GenericCamera {
  const RadialCamera& cam;
  bool project(const Eigen::Vector3d& X, Eigen::Vector2d* x) const {
    return radial::project_world_point(cam, X, x);
  }
  double truncated_sq_error(const Eigen::Vector3d& X, const Eigen::Vector2d& xm,
                            double thr2) const {
    Eigen::Vector2d xp;
    return project(X, &xp) ? std::min((xp - xm).squaredNorm(), thr2) : thr2;
  }
};

// id of a camera's model in kRationalModels, -1 if it is not in the catalogue.
int model_id(const RadialCamera& cam) {
  return radial::find_rational_model(cam.model, static_cast<int>(cam.mu.size()),
                                     static_cast<int>(cam.lambda.size()));
}

// Models flagged careful_refinement: damped and polished LO fits in every round.
bool careful_refinement(int id) {
  return id >= 0 && radial::kRationalModels[id].careful_refinement;
}

}  // namespace

bool parse_radial_model_name(const std::string& name, RadialModelSpec* spec) {
  const int id = radial::find_rational_model(name);
  if (id < 0) return false;
  const radial::RationalModelInfo& m = radial::kRationalModels[id];
  spec->id = id;
  spec->name = m.code;
  spec->model = m.kind;
  spec->np = m.np;
  spec->nd = m.nd;
  spec->upgrade_minimal = m.minimal_sample();
  return true;
}

int run_radial_upgrade(const RadialModelSpec& spec, const Points2D& x, const Points3D& X,
                       const RadialPose1D& pose, std::vector<RadialCamera>* out,
                       const radial::UpgradeOptions& opt) {
  if (spec.id < 0 || spec.id >= radial::kNumRationalModels) {
    out->clear();
    return 0;
  }
  return radial::kRationalModels[spec.id].solve(x, X, pose, out, opt);
}

// ---------------------------------------------------------------------------------------------
// Levenberg-Marquardt

namespace {

// Relative cost decrease (achieved, or predicted by the Gauss-Newton model) that ends LM.
constexpr double kLmRelTol = 1e-10;

// The Levenberg-Marquardt iteration shared by the runtime-sized refinement (models outside the
// catalogue) and FixedLm (every catalogue model, D(3,3) included): damping lm * max(H_kk, 1e-12) on
// the diagonal of the normal equations, lm / 10 on an accepted step, x 10 on a rejected one (give
// up above 1e8). Stops on a relative decrease below kLmRelTol (achieved, or predicted for a nearly
// undamped step: |r + J d|^2 = c + 2 g.d + d.H.d with g = J^T r and the undamped H = J^T J; without
// the prediction a converged start costs a cost evaluation to confirm and the rejected steps at the
// optimum raise lm by 10x each up to 1e8; a heavily damped step predicts little whether or not the
// point is optimal, hence lm <= 1e-3), or on a step negligible against the parameters.
// `normal_equations(cam, &H, &g)` and `cost(cam, &c)` return false where a point is not
// projectable; `apply(cam, d)` is the update. Returns the final cost; *cam holds the best camera.
template <class Mat, class Vec, class Cam, class NormalEquations, class Cost, class Apply>
double levenberg_marquardt(Cam* cam, double c, int max_iterations,
                           const NormalEquations& normal_equations, const Cost& cost,
                           const Apply& apply) {
  Mat H;
  Vec g;
  double lm = 1e-4;
  bool need_jac = true;
  for (int it = 0; it < max_iterations; ++it) {
    if (need_jac && !normal_equations(*cam, &H, &g)) break;
    need_jac = false;
    Mat A = H;
    for (int k = 0; k < H.rows(); ++k) A(k, k) += lm * std::max(H(k, k), 1e-12);
    const Vec d = A.ldlt().solve(-g);
    if (lm <= 1e-3 && d.allFinite() && -(2 * g.dot(d) + d.dot(H * d)) <= kLmRelTol * c) break;
    bool accepted = false;
    if (d.allFinite()) {
      const Cam cand = apply(*cam, d);
      double c2;
      if (cand.f > 0 && cost(cand, &c2) && c2 < c) {
        const double rel = (c - c2) / std::max(c, 1e-300);
        *cam = cand;
        c = c2;
        accepted = true;
        need_jac = true;
        lm = std::max(lm * 0.1, 1e-10);
        if (rel < kLmRelTol) break;
      }
    }
    if (!accepted) {
      lm *= 10;
      if (lm > 1e8) break;
    }
    if (d.allFinite() && d.norm() < 1e-12 * (1.0 + cam->t.norm() + cam->f)) break;
  }
  return c;
}

// Sum of squared residuals f S(|p|) p - x over idx; false if a point is not projectable.
bool lm_cost(const Points2D& x, const Points3D& X, const std::vector<int>& idx,
             const RadialCamera& cam, double* cost) {
  double c = 0;
  Eigen::Vector2d xp;
  for (int i : idx) {
    if (!radial::project_world_point(cam, X[i], &xp)) return false;
    c += (xp - x[i]).squaredNorm();
  }
  *cost = c;
  return std::isfinite(c);
}

// Normal equations J^T J, J^T r for parameters (dw, t, f, mu, lambda).
bool lm_normal_equations(const Points2D& x, const Points3D& X, const std::vector<int>& idx,
                         const RadialCamera& cam, Eigen::MatrixXd* H, Eigen::VectorXd* g) {
  const int np = static_cast<int>(cam.mu.size()), nd = static_cast<int>(cam.lambda.size());
  const int P = 7 + np + nd;
  H->setZero(P, P);
  g->setZero(P);
  Eigen::Matrix<double, 2, Eigen::Dynamic> J(2, P);
  std::vector<double> dmu(np), dlam(nd);
  for (int i : idx) {
    const Eigen::Vector3d Y = cam.R * X[i];
    const Eigen::Vector3d Xc = Y + cam.t;
    if (!(Xc(2) > 0)) return false;
    const double iz = 1.0 / Xc(2);
    const Eigen::Vector2d p = Xc.head<2>() * iz;
    const double r = p.norm();
    double S, dS;
    if (!radial::radial_scale(cam.model, cam.mu, cam.lambda, r, &S, &dS, dmu.data(), dlam.data()))
      return false;
    const Eigen::Vector2d res = cam.f * S * p - x[i];
    pose_focal_jacobian(cam.f, S, dS, p, r, iz, Y, J);
    for (int k = 0; k < np; ++k) J.col(7 + k) = cam.f * dmu[k] * p;
    for (int k = 0; k < nd; ++k) J.col(7 + np + k) = cam.f * dlam[k] * p;
    H->noalias() += J.transpose() * J;
    g->noalias() += J.transpose() * res;
  }
  return H->allFinite() && g->allFinite();
}

RadialCamera lm_apply(const RadialCamera& cam, const Eigen::VectorXd& d) {
  RadialCamera out = cam;
  const Eigen::Vector3d w = d.head<3>();
  const double a = w.norm();
  if (a > 0) out.R = Eigen::AngleAxisd(a, w / a).toRotationMatrix() * cam.R;
  out.t += d.segment<3>(3);
  out.f += d(6);
  const int np = static_cast<int>(cam.mu.size());
  for (int k = 0; k < np; ++k) out.mu[k] += d(7 + k);
  for (size_t k = 0; k < cam.lambda.size(); ++k) out.lambda[k] += d(7 + np + k);
  return out;
}

// The same Levenberg-Marquardt with the parameter count fixed at compile time (P = 7 + NP + ND).
template <RadialModel M, int NP, int ND>
struct FixedLm {
  static constexpr int P = 7 + NP + ND;
  using Cam = radial::FixedRadialCamera<M, NP, ND>;
  using VecP = Eigen::Matrix<double, P, 1>;
  using MatP = Eigen::Matrix<double, P, P>;

  // warm[k]: per point idx[k], the last root of the inverse of g (U models; see project_warm).
  static bool cost(const Points2D& x, const Points3D& X, const std::vector<int>& idx,
                   const Cam& cam, double* c_out, double* warm) {
    double c = 0;
    Eigen::Vector2d xp;
    for (size_t k = 0; k < idx.size(); ++k) {
      const int i = idx[k];
      if (!cam.project_warm(X[i], &xp, &warm[k])) return false;
      c += (xp - x[i]).squaredNorm();
    }
    *c_out = c;
    return std::isfinite(c);
  }

  static bool normal_equations(const Points2D& x, const Points3D& X, const std::vector<int>& idx,
                               const Cam& cam, MatP* H, VecP* g, double* warm) {
    H->setZero();
    g->setZero();
    Eigen::Matrix<double, 2, 7> J;  // pose and f columns (the rest: see below)
    double dmu[NP > 0 ? NP : 1], dlam[ND > 0 ? ND : 1];
    for (size_t kk = 0; kk < idx.size(); ++kk) {
      const int i = idx[kk];
      const Eigen::Vector3d Y = cam.R * X[i];
      const Eigen::Vector3d Xc = Y + cam.t;
      if (!(Xc(2) > 0)) return false;
      const double iz = 1.0 / Xc(2);
      const Eigen::Vector2d p = Xc.head<2>() * iz;
      const double r = p.norm();
      double S, dS;
      if (!cam.model.scale_derivs(r, &S, &dS, dmu, dlam, &warm[kk])) return false;
      const Eigen::Vector2d res = cam.f * S * p - x[i];
      pose_focal_jacobian(cam.f, S, dS, p, r, iz, Y, J);
      // The columns of f and of the distortion parameters are multiples of p:
      // J(:, 6 + k) = c_k p with c = (S, f dS/dmu, f dS/dlambda). So their blocks of J^T J are
      // c_k (J_a . p) (pose columns a < 6) and c_k c_l |p|^2, and of J^T r, c_k (p . r).
      // Lower triangle, coefficient-wise: at these sizes Eigen's rankUpdate and J^T J go
      // through its blocked GEMM kernels, whose per-call packing dominated LM.
      constexpr int C = P - 6;
      double c[C];
      c[0] = S;
      for (int k = 0; k < NP; ++k) c[1 + k] = cam.f * dmu[k];
      for (int k = 0; k < ND; ++k) c[1 + NP + k] = cam.f * dlam[k];
      double w[6];
      for (int a = 0; a < 6; ++a) {
        for (int b = 0; b <= a; ++b) (*H)(a, b) += J(0, a) * J(0, b) + J(1, a) * J(1, b);
        (*g)(a) += J(0, a) * res(0) + J(1, a) * res(1);
        w[a] = J(0, a) * p(0) + J(1, a) * p(1);
      }
      const double pp = p.squaredNorm(), pr = p.dot(res);
      for (int k = 0; k < C; ++k) {
        for (int a = 0; a < 6; ++a) (*H)(6 + k, a) += c[k] * w[a];
        for (int l = 0; l <= k; ++l) (*H)(6 + k, 6 + l) += c[k] * c[l] * pp;
        (*g)(6 + k) += c[k] * pr;
      }
    }
    H->template triangularView<Eigen::StrictlyUpper>() = H->transpose();
    return H->allFinite() && g->allFinite();
  }

  static Cam apply(const Cam& cam, const VecP& d) {
    Cam out = cam;
    const Eigen::Vector3d w = d.template head<3>();
    const double a = w.norm();
    if (a > 0) out.R = Eigen::AngleAxisd(a, w / a).toRotationMatrix() * cam.R;
    out.t += d.template segment<3>(3);
    out.f += d(6);
    for (int k = 0; k < NP; ++k) out.model.mu[k] += d(7 + k);
    for (int k = 0; k < ND; ++k) out.model.lam[k] += d(7 + NP + k);
    return out;
  }

  static double run(const Points2D& x, const Points3D& X, const std::vector<int>& idx_in,
                    RadialCamera* camera, int max_iterations) {
    Cam cam(*camera);
    std::vector<int> idx;
    idx.reserve(idx_in.empty() ? x.size() : idx_in.size());
    const size_t n = std::min(x.size(), X.size());
    Eigen::Vector2d xp;
    if (idx_in.empty()) {
      for (size_t i = 0; i < n; ++i)
        if (cam.project(X[i], &xp)) idx.push_back(static_cast<int>(i));
    } else {
      for (int i : idx_in)
        if (i >= 0 && static_cast<size_t>(i) < n && cam.project(X[i], &xp)) idx.push_back(i);
    }
    // Warm starts of the inverse of g: the measured radius |x| / f (within the noise of the
    // root for inliers), then the previous evaluation's root.
    std::vector<double> warm(idx.size());
    for (size_t k = 0; k < idx.size(); ++k) warm[k] = x[idx[k]].norm() / cam.f;
    double c;
    if (idx.empty() || !cost(x, X, idx, cam, &c, warm.data()))
      return std::numeric_limits<double>::infinity();
    if (static_cast<int>(idx.size()) * 2 < P) return c;
    c = levenberg_marquardt<MatP, VecP>(
        &cam, c, max_iterations,
        [&](const Cam& cm, MatP* H, VecP* g) {
          return normal_equations(x, X, idx, cm, H, g, warm.data());
        },
        [&](const Cam& cm, double* cc) { return cost(x, X, idx, cm, cc, warm.data()); },
        [&](const Cam& cm, const VecP& d) { return apply(cm, d); });
    camera->R = cam.R;
    camera->t = cam.t;
    camera->f = cam.f;
    for (int k = 0; k < NP; ++k) camera->mu[k] = cam.model.mu[k];
    for (int k = 0; k < ND; ++k) camera->lambda[k] = cam.model.lam[k];
    return c;
  }
};

}  // namespace

double refine_radial_camera_lm(const Points2D& x, const Points3D& X, const std::vector<int>& idx_in,
                               RadialCamera* cam, int max_iterations) {
  const int id = model_id(*cam);
  if (id >= 0)
    return dispatch_model(id, [&](auto tag) {
      using T = decltype(tag);
      return FixedLm<T::kModel, T::kNp, T::kNd>::run(x, X, idx_in, cam, max_iterations);
    });
  // Other model sizes: the runtime-sized version. Points projectable at the start.
  std::vector<int> idx;
  const size_t n = std::min(x.size(), X.size());
  Eigen::Vector2d xp;
  if (idx_in.empty()) {
    for (size_t i = 0; i < n; ++i)
      if (radial::project_world_point(*cam, X[i], &xp)) idx.push_back(static_cast<int>(i));
  } else {
    for (int i : idx_in)
      if (i >= 0 && static_cast<size_t>(i) < n && radial::project_world_point(*cam, X[i], &xp))
        idx.push_back(i);
  }
  double cost;
  if (idx.empty() || !lm_cost(x, X, idx, *cam, &cost))
    return std::numeric_limits<double>::infinity();
  const int P = 7 + static_cast<int>(cam->mu.size() + cam->lambda.size());
  if (static_cast<int>(idx.size()) * 2 < P) return cost;

  return levenberg_marquardt<Eigen::MatrixXd, Eigen::VectorXd>(
      cam, cost, max_iterations,
      [&](const RadialCamera& cm, Eigen::MatrixXd* H, Eigen::VectorXd* g) {
        return lm_normal_equations(x, X, idx, cm, H, g);
      },
      [&](const RadialCamera& cm, double* c) { return lm_cost(x, X, idx, cm, c); },
      [&](const RadialCamera& cm, const Eigen::VectorXd& d) { return lm_apply(cm, d); });
}

bool radial_normal_equations(const Points2D& x, const Points3D& X, const RadialCamera& cam,
                             Eigen::MatrixXd* H, Eigen::VectorXd* g, double* cost) {
  std::vector<int> idx(std::min(x.size(), X.size()));
  for (size_t i = 0; i < idx.size(); ++i) idx[i] = static_cast<int>(i);
  return lm_normal_equations(x, X, idx, cam, H, g) && lm_cost(x, X, idx, cam, cost);
}

// ---------------------------------------------------------------------------------------------
// Estimator

AbsolutePoseRadialEstimator::AbsolutePoseRadialEstimator(const Points2D& x, const Points3D& X,
                                                         double scale, const RadialModelSpec& spec,
                                                         const RadialRefineOptions& refine)
    : x_(x), X_(X), scale_(scale), spec_(spec), refine_(refine) {
  sample_size_ = std::max(5, spec.upgrade_minimal);
}

namespace {

// Squared distance of the measured point xm from the radial half-line {s q, s >= 0} of a 1D
// radial pose (q = the first two rows of R X + t): a lower bound of the reprojection error of
// every full camera with that pose (its projection f S(|p|) p, S > 0, lies on the half-line).
inline double radial_sq_error(const RadialPose1D& pose, const Eigen::Vector3d& X,
                              const Eigen::Vector2d& xm) {
  const Eigen::Vector2d q(pose.R.row(0).dot(X) + pose.t(0), pose.R.row(1).dot(X) + pose.t(1));
  const double dot = xm.dot(q);
  if (!(dot > 0)) return xm.squaredNorm();
  const double cross = xm(0) * q(1) - xm(1) * q(0);
  const double q2 = q.squaredNorm();
  return q2 > 0 ? cross * cross / q2 : xm.squaredNorm();
}

// f > 0 and g(r) = r h(r) increasing on [0, rmax] (checked at kMonotoneSteps radii).
constexpr int kMonotoneSteps = 16;
template <class Cam>
bool plausible_camera(const Cam& cam, double rmax) {
  if (!(cam.f > 0) || !std::isfinite(cam.f) || !std::isfinite(rmax)) return false;
  for (int k = 1; k <= kMonotoneSteps; ++k) {
    const double r = rmax * k / kMonotoneSteps;
    double dg;
    const double h = cam.model.h_dg(r * r, &dg);
    if (!(h > 0) || !(dg > 0) || !std::isfinite(h)) return false;
  }
  return true;
}

}  // namespace

void AbsolutePoseRadialEstimator::set_preemption(const std::vector<int>& subset, int min_inliers,
                                                 double thr_px) {
  pre_subset_ = &subset;
  pre_min_inliers_ = min_inliers;
  const double thr = thr_px / scale_;
  radial_thr2_ = thr * thr;
}

int AbsolutePoseRadialEstimator::count_inliers(const Model& m, double thr_px,
                                               const std::vector<int>& subset) const {
  const double thr = thr_px / scale_;
  const double thr2 = thr * thr;
  auto loop = [&](const auto& cam) {
    int ni = 0;
    for (int i : subset) ni += cam.truncated_sq_error(X_[i], x_[i], thr2) < thr2;
    return ni;
  };
  const int id = model_id(m);
  if (id < 0) return loop(GenericCamera{m});
  return dispatch_model(id, [&](auto tag) { return loop(typename decltype(tag)::Camera(m)); });
}

void AbsolutePoseRadialEstimator::generate_models(const std::vector<int>& sample,
                                                  std::vector<Model>* models) {
  xs_.resize(sample.size());
  Xs_.resize(sample.size());
  for (size_t k = 0; k < sample.size(); ++k) {
    xs_[k] = x_[sample[k]];
    Xs_[k] = X_[sample[k]];
  }
  radial::p5p_radial_1d(xs_, Xs_, &poses_);
  counters_.poses += static_cast<long>(poses_.size());
  // Radial checks of each pose (see the header); the threshold comes with set_preemption.
  if (radial_thr2_ > 0) {
    size_t kept = 0;
    for (size_t p = 0; p < poses_.size(); ++p) {
      const RadialPose1D& pose = poses_[p];
      bool ok = true;
      for (size_t k = 5; k < xs_.size() && ok; ++k)
        ok = radial_sq_error(pose, Xs_[k], xs_[k]) < radial_thr2_;
      if (!ok) {
        ++counters_.poses_rejected_sample;
        continue;
      }
      if (pre_subset_ && pre_min_inliers_ > 0) {
        const std::vector<int>& sub = *pre_subset_;
        const int m = static_cast<int>(sub.size());
        int ni = 0;
        for (int k = 0; k < m; ++k) {
          ni += radial_sq_error(pose, X_[sub[k]], x_[sub[k]]) < radial_thr2_;
          if (ni >= pre_min_inliers_ || ni + (m - 1 - k) < pre_min_inliers_) break;
        }
        if (ni < pre_min_inliers_) {
          ++counters_.poses_rejected_subset;
          continue;
        }
      }
      poses_[kept++] = pose;
    }
    poses_.resize(kept);
  }
  if (poses_.empty()) return;
  // The upgrade gets exactly its minimal K = 2 + np + nd points (the first K of the sample):
  // for K < 5 (D(1,0), D(2,0), U(0,1), U(1,0), U(0,2)) the remaining P5P points would make it
  // a non-minimal least-squares solve (Gram compression, eigensolver, Gauss-Newton over all
  // points), several times the cost of the exact minimal solve, for a model that is scored on
  // all the data and refined by LO anyway.
  if (spec_.upgrade_minimal < static_cast<int>(xs_.size())) {
    xs_.resize(spec_.upgrade_minimal);
    Xs_.resize(spec_.upgrade_minimal);
  }
  const bool undist = spec_.model == RadialModel::kUndistortion;
  auto plausible = [&](const RadialCamera& c) {
    // the sample's largest radius: pinhole |p| (D) or |x| / f (U)
    double rmax = 0;
    for (size_t k = 0; k < xs_.size(); ++k) {
      if (undist) {
        rmax = std::max(rmax, xs_[k].norm() / c.f);
      } else {
        const Eigen::Vector3d Xc = c.R * Xs_[k] + c.t;
        if (!(Xc(2) > 0)) return false;
        rmax = std::max(rmax, Xc.head<2>().norm() / Xc(2));
      }
    }
    const int id = model_id(c);
    if (id < 0) return c.f > 0 && std::isfinite(c.f);
    return dispatch_model(id, [&](auto tag) {
      return plausible_camera(typename decltype(tag)::Camera(c), rmax);
    });
  };
  for (const RadialPose1D& pose : poses_) {
    run_radial_upgrade(spec_, xs_, Xs_, pose, &cams_);
    for (const RadialCamera& c : cams_) {
      if (plausible(c))
        models->push_back(c);
      else
        ++counters_.solutions_rejected;
    }
  }
}

double AbsolutePoseRadialEstimator::score_model(const Model& m, double thr_px, double best_score,
                                                int* num_inliers) const {
  const double thr = thr_px / scale_;  // normalised units
  const double thr2 = thr * thr;
  const double best_n = best_score / (scale_ * scale_);
  const int id = model_id(m);
  auto loop = [&](const auto& cam) {
    double score = 0;
    int ni = 0;
    const size_t n = x_.size();
    for (size_t i = 0; i < n; ++i) {
      const double e2 = cam.truncated_sq_error(X_[i], x_[i], thr2);
      if (e2 < thr2) ++ni;
      score += e2;
      if (score > best_n) break;  // cannot beat the best model
    }
    *num_inliers = ni;
    return score * scale_ * scale_;
  };
  if (id < 0) return loop(GenericCamera{m});
  return dispatch_model(id, [&](auto tag) { return loop(typename decltype(tag)::Camera(m)); });
}

void AbsolutePoseRadialEstimator::inliers(const Model& m, double thr_px,
                                          std::vector<int>* idx) const {
  const double thr = thr_px / scale_;
  const double thr2 = thr * thr;
  idx->clear();
  auto loop = [&](const auto& cam) {
    for (size_t i = 0; i < x_.size(); ++i)
      if (cam.truncated_sq_error(X_[i], x_[i], thr2) < thr2) idx->push_back(static_cast<int>(i));
  };
  const int id = model_id(m);
  if (id < 0) return loop(GenericCamera{m});
  dispatch_model(id, [&](auto tag) { loop(typename decltype(tag)::Camera(m)); });
}

void AbsolutePoseRadialEstimator::squared_errors_px(const Model& m, std::vector<double>* e2) const {
  e2->resize(x_.size());
  auto loop = [&](const auto& cam) {
    Eigen::Vector2d xp;
    for (size_t i = 0; i < x_.size(); ++i)
      (*e2)[i] = cam.project(X_[i], &xp) ? (xp - x_[i]).squaredNorm() * scale_ * scale_
                                         : std::numeric_limits<double>::infinity();
  };
  const int id = model_id(m);
  if (id < 0) return loop(GenericCamera{m});
  dispatch_model(id, [&](auto tag) { loop(typename decltype(tag)::Camera(m)); });
}

void AbsolutePoseRadialEstimator::refine_model(const std::vector<int>& idx, Model* m) {
  // Candidates: the current model and the non-minimal linear fits on (at most kMaxFitPoints,
  // evenly strided, of) the inliers (non-minimal P5P, then the damped upgrade (19)); the one with
  // the lowest cost on those points (unprojectable points count as large errors) is refined by
  // LM on all of idx. The fits are skipped for a model that is one of the last refinements'
  // outputs (later LO rounds, and the final refinement of an LO result, start from an LM
  // optimum on nearly the same inliers, which the linear fits practically never beat). They are
  // linear only -- the SVD P5P and the upgrade's roots with the linear recovery (18)-(19),
  // without the Gauss-Newton polishing of either -- since LM refines all parameters jointly
  // right after (with the polishing, the two fits cost as much as the rest of the localisation,
  // for no change in any result of `radsfm bench localize`). A model flagged careful_refinement
  // in the catalogue would keep both polishings and run the fits in every round (D(3,3) did
  // until its fits were bounded: on a few hundred points, LM from the linear fits is at least
  // as accurate, at a tenth of the time).
  const bool careful = careful_refinement(spec_.id);
  bool same = false;
  for (const RadialCamera& c : refined_) same = same || (m->f == c.f && m->t == c.t && m->R == c.R);
  const bool fresh = careful || !same;
  const bool polish = careful;
  if (refine_.nonminimal && fresh && static_cast<int>(idx.size()) > sample_size_) {
    detail::strided_subset(idx, kMaxFitPoints, &fit_idx_);
    xs_.resize(fit_idx_.size());
    Xs_.resize(fit_idx_.size());
    for (size_t k = 0; k < fit_idx_.size(); ++k) {
      xs_[k] = x_[fit_idx_[k]];
      Xs_[k] = X_[fit_idx_[k]];
    }
    radial::p5p_radial_1d_nonminimal(xs_, Xs_, &poses_, polish ? 10 : 0);
    radial::UpgradeOptions uopt;
    uopt.damping = refine_.damping;
    if (!polish) uopt.polish_iterations = 0;
    // Cost on the inliers with errors capped at a large value (robust to the odd bad point).
    auto capped_cost = [&](const RadialCamera& c) {
      auto loop = [&](const auto& cam) {
        const double cap2 = 1.0;  // (scale)^2 px^2: half-diagonal
        double s = 0;
        Eigen::Vector2d xp;
        for (size_t k = 0; k < xs_.size(); ++k)
          s += cam.project(Xs_[k], &xp) ? std::min((xp - xs_[k]).squaredNorm(), cap2) : cap2;
        return s;
      };
      const int id = model_id(c);
      if (id < 0) return loop(GenericCamera{c});
      return dispatch_model(id, [&](auto tag) { return loop(typename decltype(tag)::Camera(c)); });
    };
    double best = capped_cost(*m);
    for (size_t p = 0; p < poses_.size() && p < 2; ++p) {
      run_radial_upgrade(spec_, xs_, Xs_, poses_[p], &cams_, uopt);
      for (const RadialCamera& c : cams_) {
        const double s = capped_cost(c);
        if (s < best) {
          best = s;
          *m = c;
        }
      }
    }
  }
  if (refine_.nonlinear) refine_radial_camera_lm(x_, X_, idx, m, refine_.max_lm_iterations);
  if (refined_.size() >= kRememberRefined) refined_.erase(refined_.begin());
  refined_.push_back(*m);
}

// ---------------------------------------------------------------------------------------------

RadialLocalizeResult localize_radial(const std::vector<Eigen::Vector2d>& pixels, const Points3D& X,
                                     const Eigen::Vector2d& pp, double scale,
                                     const std::string& model, const RadialLocalizeOptions& opt) {
  RadialLocalizeResult res;
  RadialModelSpec spec;
  if (!parse_radial_model_name(model, &spec)) {
    res.message = "unknown model '" + model + "' (use " + radial::rational_model_codes() + ")";
    return res;
  }
  res.camera.model = spec.model;
  res.camera.mu.assign(spec.np, 0.0);
  res.camera.lambda.assign(spec.nd, 0.0);
  if (!(scale > 0) || !std::isfinite(scale)) {
    res.message = "scale must be positive";
    return res;
  }
  const size_t n = pixels.size();
  res.inlier_mask.assign(n, 0);
  if (X.size() != n) {
    res.message = "points2D and points3D differ in length";
    return res;
  }
  Points2D x(n);
  for (size_t i = 0; i < n; ++i) x[i] = (pixels[i] - pp) / scale;
  AbsolutePoseRadialEstimator est(x, X, scale, spec, opt.refine);
  if (static_cast<int>(n) < est.sample_size()) {
    res.message = "fewer than " + std::to_string(est.sample_size()) + " matches (got " +
                  std::to_string(n) + ")";
    return res;
  }
  RadialCamera best;
  std::vector<int> inl;
  res.stats = lo_ransac(est, opt.ransac, &best, &inl);
  res.counters = est.counters();
  if (!res.stats.found) {
    res.message = "no model found (degenerate data or all samples failed)";
    return res;
  }
  if (static_cast<int>(inl.size()) < est.sample_size()) {
    res.message = "too few inliers (" + std::to_string(inl.size()) + ")";
    // Still report the best model found.
  } else {
    res.success = true;
  }
  res.stats.num_inliers = static_cast<int>(inl.size());
  res.stats.inlier_ratio = static_cast<double>(inl.size()) / n;
  std::vector<double> e2;
  est.squared_errors_px(best, &e2);
  double sum = 0;
  for (int i : inl) {
    res.inlier_mask[i] = 1;
    sum += std::sqrt(e2[i]);
  }
  res.mean_error_px = inl.empty() ? 0.0 : sum / inl.size();
  res.camera = best;
  res.camera.f = best.f * scale;
  return res;
}

}  // namespace radsfm::robust
