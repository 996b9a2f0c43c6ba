// Per-image localisation with unknown focal length and rational radial distortion (paper 001,
// Larsson et al. ICCV 2019): LO-RANSAC (robust/lo_ransac.h) over the two-stage minimal solver
// (1D radial P5P, then an upgrade solver for t3, f, mu, lambda), scored by the distorted pixel
// reprojection error, with local optimisation = non-minimal linear fits (non-minimal P5P +
// damped upgrade, eq. (19)) on the inliers followed by Levenberg-Marquardt on (R, t, f, mu,
// lambda); the non-minimal fits are skipped when the model to refine is one of the last
// refinements' outputs (later LO rounds). The RANSAC samples feed the upgrade solver exactly its
// minimal number of points. The hot loops (scoring, LM) run on fixed-size models
// (solvers/rational_model_fixed.h).
//
// At thousands of matches the cost is kept to a few full passes over the data (issue 13): a 1D
// radial pose whose further sample points are not radial inliers, or which has too few radial
// inliers on the preemptive subset, is not upgraded (the upgrade, ~50 us for D(3,3), is the
// expensive stage of a sample); implausible upgrade solutions are dropped; camera hypotheses
// go through the preemptive test of lo_ransac.h before full MSAC scoring; LO is bounded
// (lo_max_points, lo_max_runs; fits on at most kMaxFitPoints).
//
// Units: pixels are centred on the principal point and divided by `scale` (e.g. the image
// half-diagonal) before solving; the estimator works in these normalised units and reports the
// error in pixels (times scale). The distortion parameters are scale-free (h takes |p| or |x|/f),
// so only f changes between normalised (f_n) and pixel (f_n * scale) units.
#pragma once

#include <string>
#include <vector>

#include "robust/lo_ransac.h"
#include "solvers/radial_types.h"
#include "solvers/radial_upgrade.h"

namespace radsfm::robust {

// A model of the catalogue solvers/rational_models.h (D10, D20, ..., U03; case-insensitive). The
// RANSAC sample is max(5, upgrade_minimal) points (D33: 8; the 1D radial pose uses the first 5).
struct RadialModelSpec {
  std::string name;
  radial::RadialModel model = radial::RadialModel::kDistortion;
  int np = 0, nd = 0;
  int upgrade_minimal = 0;  // minimal sample of the upgrade solver (2 + np + nd)
  int id = -1;              // index in radial::kRationalModels (fixed-size dispatch)
};
bool parse_radial_model_name(const std::string& name, RadialModelSpec* spec);

// Runs the upgrade solver of `spec` on the given (normalised) points.
int run_radial_upgrade(const RadialModelSpec& spec, const radial::Points2D& x,
                       const radial::Points3D& X, const radial::RadialPose1D& pose,
                       std::vector<radial::RadialCamera>* out,
                       const radial::UpgradeOptions& opt = radial::UpgradeOptions());

struct RadialRefineOptions {
  double damping = 1e-6;  // relative eps of eq. (19) in the non-minimal upgrade
  int max_lm_iterations = 30;
  bool nonminimal = true;  // non-minimal P5P + upgrade before LM
  bool nonlinear = true;   // LM
};

// Levenberg-Marquardt on (rotation-vector update of R, t, f, mu, lambda) minimising the squared
// reprojection error (normalised units) of the points `idx` (all if empty). Points not projectable
// at the start are ignored; steps that increase the cost, make f <= 0 or make a used point
// unprojectable are rejected. Returns the final cost (sum of squared residuals).
double refine_radial_camera_lm(const radial::Points2D& x, const radial::Points3D& X,
                               const std::vector<int>& idx, radial::RadialCamera* cam,
                               int max_iterations = 30);

// The Gauss-Newton normal equations of that refinement at *cam over all points: H = J^T J and
// g = J^T r (P = 7 + np + nd; parameters: rotation-vector update dw with R <- exp(dw) R, t, f,
// mu, lambda), analytic J of the residuals r_i = f S(|p_i|) p_i - x_i (units of x), and the
// cost sum |r_i|^2. False if a point is behind the camera or outside the model's invertible
// range.
bool radial_normal_equations(const radial::Points2D& x, const radial::Points3D& X,
                             const radial::RadialCamera& cam, Eigen::MatrixXd* H,
                             Eigen::VectorXd* g, double* cost);

class AbsolutePoseRadialEstimator {
 public:
  using Model = radial::RadialCamera;

  // x: normalised image points ((pixel - pp) / scale); X world points; scale converts the
  // normalised errors to pixels.
  AbsolutePoseRadialEstimator(const radial::Points2D& x, const radial::Points3D& X, double scale,
                              const RadialModelSpec& spec,
                              const RadialRefineOptions& refine = RadialRefineOptions());

  int sample_size() const { return sample_size_; }
  int num_data() const { return static_cast<int>(x_.size()); }
  // P5P on the first 5 sample points, then, per 1D radial pose that passes the radial checks
  // below, the upgrade on the first upgrade_minimal points; solutions failing the cheap checks
  // below are dropped. Radial checks (the error across the radial half-line of a pose, which
  // bounds the full error from below whatever f, t3 and the distortion): every further sample
  // point (D(3,3): points 6-8) must be a radial inlier, and with set_preemption the pose needs
  // at least min_inliers radial inliers on the subset. Cheap checks: f > 0, g' > 0 (g(r) =
  // r h(r) increasing) on [0, the sample's largest radius] (D: pinhole radii; U: |x| / f).
  void generate_models(const std::vector<int>& sample, std::vector<Model>* models);
  double score_model(const Model& m, double thr_px, double best_score, int* num_inliers) const;
  void inliers(const Model& m, double thr_px, std::vector<int>* idx) const;
  // Non-minimal fits on at most kMaxFitPoints of idx (evenly strided), LM on all of idx.
  void refine_model(const std::vector<int>& idx, Model* m);
  // Preemptive verification (robust/lo_ransac.h).
  int count_inliers(const Model& m, double thr_px, const std::vector<int>& subset) const;
  void set_preemption(const std::vector<int>& subset, int min_inliers, double thr_px);

  // Counters of generate_models.
  struct Counters {
    long poses = 0;                  // 1D radial poses from P5P
    long poses_rejected_sample = 0;  // a further sample point is not a radial inlier
    long poses_rejected_subset = 0;  // too few radial inliers on the preemptive subset
    long solutions_rejected = 0;     // upgrade solutions failing the cheap checks
  };
  const Counters& counters() const { return counters_; }
  static constexpr int kMaxFitPoints = 200;

  // Per-point squared pixel errors (infinity where not projectable).
  void squared_errors_px(const Model& m, std::vector<double>* e2) const;

 private:
  const radial::Points2D& x_;
  const radial::Points3D& X_;
  double scale_;
  RadialModelSpec spec_;
  RadialRefineOptions refine_;
  int sample_size_;
  // scratch
  radial::Points2D xs_;
  radial::Points3D Xs_;
  std::vector<radial::RadialPose1D> poses_;
  std::vector<radial::RadialCamera> cams_;
  // outputs of the last refine_model calls (a model among them skips the non-minimal fits)
  std::vector<radial::RadialCamera> refined_;
  static constexpr size_t kRememberRefined = 8;
  std::vector<int> fit_idx_;
  // preemption (set_preemption); radial threshold in normalised units, squared
  const std::vector<int>* pre_subset_ = nullptr;
  int pre_min_inliers_ = 0;
  double radial_thr2_ = 0;
  Counters counters_;
};

struct RadialLocalizeOptions {
  RansacOptions ransac;
  RadialRefineOptions refine;
};

struct RadialLocalizeResult {
  bool success = false;
  std::string message;
  radial::RadialCamera camera;  // f in PIXELS; R, t cam_from_world; mu, lambda scale-free
  std::vector<char> inlier_mask;
  RansacStats stats;
  AbsolutePoseRadialEstimator::Counters counters;
  double mean_error_px = 0;  // over the inliers
};

// pixels (N), world points (N), principal point and scale in pixels, model code as above.
RadialLocalizeResult localize_radial(const std::vector<Eigen::Vector2d>& pixels,
                                     const radial::Points3D& X, const Eigen::Vector2d& pp,
                                     double scale, const std::string& model,
                                     const RadialLocalizeOptions& opt = RadialLocalizeOptions());

}  // namespace radsfm::robust
