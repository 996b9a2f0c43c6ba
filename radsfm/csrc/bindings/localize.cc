// Per-image localisation with unknown focal length and rational radial distortion (paper 001):
// LO-RANSAC over 1D radial P5P + upgrade (robust/estimators/absolute_pose_radial.h), projection
// with the rational model (solvers/rational_model.h), the catalogue of named models
// (solvers/rational_models.h) and the RANSAC options (robust/lo_ransac.h).
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <cmath>
#include <limits>
#include <memory>
#include <optional>

#include "bindings/common.h"
#include "robust/estimators/absolute_pose_radial.h"
#include "robust/lo_ransac.h"
#include "solvers/rational_model.h"
#include "solvers/rational_models.h"

namespace radsfm::bindings {
namespace {

using radial::RadialCamera;
using radial::RadialModel;

NpArray<double> mat3_np(const Eigen::Matrix3d& R) {
  std::vector<double> v(9);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) v[3 * r + c] = R(r, c);
  return to_numpy(std::move(v), {3, 3});
}

// "D"/"U" or a full name such as "D20" (then the parameter counts are checked).
RadialModel model_kind(const std::string& name, size_t nmu, size_t nlam) {
  if (name.empty()) throw std::invalid_argument("model must be 'D', 'U' or e.g. 'D20'");
  const char k = static_cast<char>(std::toupper(static_cast<unsigned char>(name[0])));
  if (k != 'D' && k != 'U') throw std::invalid_argument("model must start with 'D' or 'U'");
  if (name.size() > 1) {
    robust::RadialModelSpec spec;
    if (!robust::parse_radial_model_name(name, &spec))
      throw std::invalid_argument("unknown model '" + name + "'");
    if (static_cast<size_t>(spec.np) != nmu || static_cast<size_t>(spec.nd) != nlam)
      throw std::invalid_argument("model " + spec.name + " takes " + std::to_string(spec.np) +
                                  " mu and " + std::to_string(spec.nd) + " lambda values");
  }
  return k == 'D' ? RadialModel::kDistortion : RadialModel::kUndistortion;
}

// A rational radial camera from the Python arguments (R (3,3) cam_from_world, t (3), f, mu,
// lambda, model name as in model_kind).
RadialCamera read_camera(const CArray<double>& R, const CArray<double>& t, double f,
                         const std::vector<double>& mu, const std::vector<double>& lambda,
                         const std::string& model) {
  check_shape(R, {3, 3}, "R");
  if (t.size() != 3) throw std::invalid_argument("t must have 3 values");
  RadialCamera cam;
  cam.model = model_kind(model, mu.size(), lambda.size());
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) cam.R(r, c) = R.data()[3 * r + c];
  cam.t << t.data()[0], t.data()[1], t.data()[2];
  cam.f = f;
  cam.mu = mu;
  cam.lambda = lambda;
  return cam;
}

template <class F>
nb::tuple radius_map(const CArray<double>& r, F&& f) {
  const size_t n = r.size();
  std::vector<double> out(n);
  std::vector<char> ok(n);
  for (size_t i = 0; i < n; ++i) {
    double v;
    ok[i] = f(r.data()[i], &v);
    out[i] = ok[i] ? v : std::numeric_limits<double>::quiet_NaN();
  }
  return nb::make_tuple(to_numpy(std::move(out), {n}), bool_array(ok));
}

}  // namespace

void register_localize(nb::module_& m) {
  nb::class_<radial::RationalModelInfo>(
      m, "RationalModelInfo",
      "A named rational radial model with a minimal upgrade solver (rational_models()).")
      .def_prop_ro(
          "code", [](const radial::RationalModelInfo& i) { return std::string(i.code); },
          "Model code, e.g. 'D20' (the model argument of localize_radial).")
      .def_prop_ro(
          "name", [](const radial::RationalModelInfo& i) { return std::string(i.name); },
          "The paper's notation, e.g. 'D(2,0)'.")
      .def_prop_ro(
          "kind",
          [](const radial::RationalModelInfo& i) { return std::string(1, i.kind_letter()); },
          "'D' (distortion model) or 'U' (undistortion model).")
      .def_prop_ro(
          "num_mu", [](const radial::RationalModelInfo& i) { return i.np; },
          "Numerator coefficients mu (np).")
      .def_prop_ro(
          "num_lambda", [](const radial::RationalModelInfo& i) { return i.nd; },
          "Denominator coefficients lambda (nd).")
      .def_prop_ro(
          "minimal_sample", [](const radial::RationalModelInfo& i) { return i.minimal_sample(); },
          "Minimal sample of the upgrade solver, 2 + num_mu + num_lambda.")
      .def("__repr__", [](const radial::RationalModelInfo& i) {
        return std::string("RationalModelInfo(code='") + i.code + "', name='" + i.name + "')";
      });

  m.def(
      "rational_models",
      [] {
        return std::vector<radial::RationalModelInfo>(std::begin(radial::kRationalModels),
                                                      std::end(radial::kRationalModels));
      },
      "The catalogue of named rational radial models (D10, D20, ...), in its order.");

  nb::class_<robust::RansacOptions>(
      m, "RansacOptions",
      "LO-RANSAC settings (robust/lo_ransac.h); the defaults of localize_radial.")
      .def(nb::init<>())
      .def_rw("max_error", &robust::RansacOptions::max_error,
              "Inlier threshold in the estimator's error units (localize_radial: pixels).")
      .def_rw("min_iterations", &robust::RansacOptions::min_iterations)
      .def_rw("max_iterations", &robust::RansacOptions::max_iterations)
      .def_rw("confidence", &robust::RansacOptions::confidence,
              "Confidence of the adaptive stopping rule.")
      .def_rw("seed", &robust::RansacOptions::seed)
      .def_rw("lo", &robust::RansacOptions::lo, "Local optimisation on every new best model.")
      .def_rw("lo_max_rounds", &robust::RansacOptions::lo_max_rounds,
              "Inliers -> refine -> rescore rounds per LO run (while improving).")
      .def_rw("lo_max_points", &robust::RansacOptions::lo_max_points,
              "LO in the loop refines on at most this many inliers, evenly strided (0: all).")
      .def_rw("lo_max_runs", &robust::RansacOptions::lo_max_runs,
              "LO runs in the loop (only on a new best model, never twice from one inlier set).")
      .def_rw("final_refinement", &robust::RansacOptions::final_refinement,
              "One more local optimisation of the best model after the loop, on all its inliers.")
      .def_rw("preemptive_points", &robust::RansacOptions::preemptive_points,
              "Subset size of the preemptive test (models that cannot match the best model's\n"
              "inlier ratio on it are not scored on all the data; 0: off, off if N <= 2 m).")
      .def("check", &robust::RansacOptions::check,
           "Raises ValueError naming the first invalid setting.");

  m.def(
      "localize_radial",
      [](const CArray<double>& points2D, const CArray<double>& points3D,
         const CArray<double>& principal_point, double scale, const std::string& model,
         std::optional<double> max_error, std::optional<int> min_iterations,
         std::optional<int> max_iterations, std::optional<double> confidence,
         std::optional<uint64_t> seed, std::optional<bool> lo, std::optional<bool> refine,
         const std::optional<robust::RansacOptions>& options) {
        const auto px = read_points2(points2D, "points2D");
        const auto X = read_points3(points3D, "points3D");
        if (principal_point.size() != 2)
          throw std::invalid_argument("principal_point must have 2 values");
        const Eigen::Vector2d pp(principal_point.data()[0], principal_point.data()[1]);
        robust::RadialLocalizeOptions opt;
        // Defaults: options, else a default-constructed RansacOptions (robust/lo_ransac.h); the
        // keywords that are given override them.
        if (options) opt.ransac = *options;
        if (max_error) opt.ransac.max_error = *max_error;
        if (min_iterations) opt.ransac.min_iterations = *min_iterations;
        if (max_iterations) opt.ransac.max_iterations = *max_iterations;
        if (confidence) opt.ransac.confidence = *confidence;
        if (seed) opt.ransac.seed = *seed;
        if (lo) opt.ransac.lo = *lo;
        if (refine) opt.ransac.final_refinement = *refine;
        opt.ransac.check();
        robust::RadialLocalizeResult res;
        {
          nb::gil_scoped_release release;
          res = robust::localize_radial(px, X, pp, scale, model, opt);
        }
        nb::dict d;
        d["success"] = res.success;
        d["R"] = mat3_np(res.camera.R);
        d["t"] =
            to_numpy(std::vector<double>{res.camera.t(0), res.camera.t(1), res.camera.t(2)}, {3});
        d["f"] = res.camera.f;
        d["mu"] = nb::cast(res.camera.mu);
        d["lambda"] = nb::cast(res.camera.lambda);
        robust::RadialModelSpec spec;
        d["model"] = robust::parse_radial_model_name(model, &spec) ? spec.name : model;
        d["inliers"] = bool_array(res.inlier_mask);
        d["num_inliers"] = res.stats.num_inliers;
        d["iterations"] = res.stats.iterations;
        d["lo_runs"] = res.stats.lo_runs;
        d["models_evaluated"] = res.stats.models_evaluated;
        d["hypotheses_scored_full"] = res.stats.models_scored_full;
        d["hypotheses_preempted"] = res.stats.models_preempted;
        d["poses"] = res.counters.poses;
        d["poses_rejected"] =
            res.counters.poses_rejected_sample + res.counters.poses_rejected_subset;
        d["solutions_rejected"] = res.counters.solutions_rejected;
        d["lo_skipped"] = res.stats.lo_skipped;
        d["best_score"] = res.stats.best_score;
        d["mean_error_px"] = res.mean_error_px;
        d["message"] = res.message;
        return d;
      },
      nb::arg("points2D"), nb::arg("points3D"), nb::arg("principal_point"), nb::arg("scale"),
      nb::arg("model"), nb::arg("max_error") = nb::none(), nb::arg("min_iterations") = nb::none(),
      nb::arg("max_iterations") = nb::none(), nb::arg("confidence") = nb::none(),
      nb::arg("seed") = nb::none(), nb::arg("lo") = nb::none(), nb::arg("refine") = nb::none(),
      nb::kw_only(), nb::arg("options") = nb::none(),
      "Localise one image from 2D-3D matches with unknown focal length and rational radial\n"
      "distortion (Larsson et al. ICCV 2019): LO-RANSAC over 1D radial P5P + upgrade solver,\n"
      "MSAC on the distorted pixel reprojection error, LO = non-minimal P5P + damped upgrade +\n"
      "Levenberg-Marquardt on (R, t, f, mu, lambda).\n\n"
      "points2D (N,2) pixels, points3D (N,3) world, principal_point (2,) pixels (= distortion\n"
      "centre), scale: normalisation in pixels (e.g. image half-diagonal), model: a code of\n"
      "rational_models() (D33: sample of 8). RANSAC settings: options (a RansacOptions; default\n"
      "RansacOptions()), overridden by the keywords that are given: max_error (inlier threshold\n"
      "in pixels), min_iterations, max_iterations, confidence, seed, lo (local optimisation on\n"
      "each new best model), refine (final refinement of the best model,\n"
      "RansacOptions.final_refinement).\n\n"
      "Returns a dict: success, R (3,3), t (3,) (cam_from_world, world units), f (PIXELS), mu,\n"
      "lambda (lists), model, inliers (N,) bool, num_inliers, iterations, lo_runs, lo_skipped\n"
      "(new best models without LO: same inlier set as an earlier LO, or lo_max_runs reached),\n"
      "models_evaluated (camera hypotheses generated) = hypotheses_preempted (rejected by the\n"
      "preemptive test on a subset) + hypotheses_scored_full, poses (1D radial P5P poses),\n"
      "poses_rejected (by the radial checks before the upgrade), solutions_rejected (upgrade\n"
      "solutions with f <= 0 or a non-monotone distortion over the sample), best_score (MSAC,\n"
      "px^2), mean_error_px (over inliers), message (why it failed). Pixel convention of the "
      "distortion: h(r) = (1 + sum mu_k r^2k) / (1 + sum\n"
      "lambda_k r^2k) takes r = |p| (D: x - pp = f h(|p|) p, p pinhole projection) or\n"
      "r = |x - pp| / f (U: p = h(r) (x - pp) / f), i.e. radii in units of f pixels; these are\n"
      "scale-free, so mu and lambda are the same in normalised and pixel units and only f\n"
      "carries the scale.");

  m.def(
      "project_radial",
      [](const CArray<double>& points3D, const CArray<double>& R, const CArray<double>& t, double f,
         const std::vector<double>& mu, const std::vector<double>& lambda, const std::string& model,
         const CArray<double>& principal_point) {
        const auto X = read_points3(points3D, "points3D");
        if (principal_point.size() != 2)
          throw std::invalid_argument("principal_point must have 2 values");
        const RadialCamera cam = read_camera(R, t, f, mu, lambda, model);
        const Eigen::Vector2d pp(principal_point.data()[0], principal_point.data()[1]);
        const size_t n = X.size();
        std::vector<double> out(2 * n);
        std::vector<char> ok(n);
        {
          nb::gil_scoped_release release;
          Eigen::Vector2d x;
          for (size_t i = 0; i < n; ++i) {
            ok[i] = radial::project_world_point(cam, X[i], &x);
            if (!ok[i])
              x.setConstant(std::numeric_limits<double>::quiet_NaN());
            else
              x += pp;
            out[2 * i] = x(0);
            out[2 * i + 1] = x(1);
          }
        }
        return nb::make_tuple(to_numpy(std::move(out), {n, 2}), bool_array(ok));
      },
      nb::arg("points3D"), nb::arg("R"), nb::arg("t"), nb::arg("f"), nb::arg("mu"),
      nb::arg("lambda_"), nb::arg("model"), nb::arg("principal_point"),
      "Project world points (N,3) with a rational radial camera (cam_from_world R, t; f in\n"
      "pixels; model 'D'/'U' or e.g. 'D20'; mu, lambda in the scale-free convention of\n"
      "localize_radial).\n"
      "Returns (pixels (N,2), valid (N,) bool); invalid (behind the camera or outside the\n"
      "invertible region of the model) points get NaN.");

  m.def(
      "radial_normal_equations",
      [](const CArray<double>& points2D, const CArray<double>& points3D, const CArray<double>& R,
         const CArray<double>& t, double f, const std::vector<double>& mu,
         const std::vector<double>& lambda, const std::string& model) {
        const auto x = read_points2(points2D, "points2D");
        const auto X = read_points3(points3D, "points3D");
        if (x.size() != X.size())
          throw std::invalid_argument("points2D and points3D must have the same length");
        const RadialCamera cam = read_camera(R, t, f, mu, lambda, model);
        Eigen::MatrixXd H;
        Eigen::VectorXd g;
        double cost = std::numeric_limits<double>::quiet_NaN();
        bool ok;
        {
          nb::gil_scoped_release release;
          ok = robust::radial_normal_equations(x, X, cam, &H, &g, &cost);
        }
        const size_t P = static_cast<size_t>(7 + mu.size() + lambda.size());
        std::vector<double> h(P * P, std::numeric_limits<double>::quiet_NaN()), gv(P, h[0]);
        if (ok)
          for (size_t r = 0; r < P; ++r) {
            gv[r] = g(r);
            for (size_t c = 0; c < P; ++c) h[r * P + c] = H(r, c);
          }
        if (!ok) cost = std::numeric_limits<double>::quiet_NaN();
        return nb::make_tuple(to_numpy(std::move(h), {P, P}), to_numpy(std::move(gv), {P}), cost,
                              ok);
      },
      nb::arg("points2D"), nb::arg("points3D"), nb::arg("R"), nb::arg("t"), nb::arg("f"),
      nb::arg("mu"), nb::arg("lambda_"), nb::arg("model"),
      "Gauss-Newton normal equations of the localisation's refinement at a camera: (H = J^T J\n"
      "(P,P), g = J^T r (P,), cost = |r|^2, ok) over parameters (rotation-vector update dw with R "
      "<- exp(dw) R,\n"
      "t, f, mu, lambda), residuals r_i = f h p_i - x_i with x (N,2) centred on the principal\n"
      "point (pixels), analytic J. ok is False (H, g, cost NaN) if a point is not projectable.");

  m.def(
      "distort_radius",
      [](const CArray<double>& r, const std::vector<double>& mu, const std::vector<double>& lambda,
         const std::string& model) {
        const RadialModel k = model_kind(model, mu.size(), lambda.size());
        return radius_map(r, [&](double v, double* o) {
          return radial::distort_radius(k, mu, lambda, v, o);
        });
      },
      nb::arg("r"), nb::arg("mu"), nb::arg("lambda_"), nb::arg("model"),
      "Pinhole radius |p| -> distorted radius |x| / f (D: r h(r); U: 1D Newton inverse of\n"
      "r h(r)). Returns (radii, valid).");

  m.def(
      "undistort_radius",
      [](const CArray<double>& r, const std::vector<double>& mu, const std::vector<double>& lambda,
         const std::string& model) {
        const RadialModel k = model_kind(model, mu.size(), lambda.size());
        return radius_map(r, [&](double v, double* o) {
          return radial::undistort_radius(k, mu, lambda, v, o);
        });
      },
      nb::arg("r"), nb::arg("mu"), nb::arg("lambda_"), nb::arg("model"),
      "Distorted radius |x| / f -> pinhole radius |p| (U: r h(r); D: 1D Newton inverse).\n"
      "Returns (radii, valid).");

  m.def("ransac_required_iterations", &robust::ransac_required_iterations, nb::arg("inlier_ratio"),
        nb::arg("sample_size"), nb::arg("confidence"), nb::arg("min_iterations") = 0,
        nb::arg("max_iterations") = 1000000,
        "Adaptive RANSAC iteration count ceil(log(1 - confidence) / log(1 - w^s)), clamped.");
}

}  // namespace radsfm::bindings
