// radsfm._testing: test- and benchmark-only bindings, kept out of the runtime module _core (the
// same static core library radsfm_core): the in-C++ timing loops of `radsfm bench` and the
// LO-RANSAC line fit that tests robust/lo_ransac.h on a mock estimator.
#include <nanobind/nanobind.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <chrono>

#include "bindings/common.h"
#include "robust/lo_ransac.h"
#include "solvers/p5p_radial_1d.h"
#include "solvers/radial_upgrade.h"
#include "solvers/rational_models.h"
#include "testing/line_estimator.h"
#include "triangulation/itd.h"
#include "triangulation/lindstrom.h"
#include "triangulation/linear.h"

namespace nb = nanobind;

namespace radsfm::bindings {
namespace {

using radial::Points2D;
using radial::Points3D;
using radial::RadialCamera;
using radial::RadialPose1D;

// Best of `repeats` single-thread ns per call of fn(i), i in [0, n).
template <typename Fn>
double time_ns_per_call(int64_t n, int repeats, Fn&& fn) {
  double best = 1e300;
  for (int r = 0; r < repeats; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    for (int64_t i = 0; i < n; ++i) fn(i);
    const auto t1 = std::chrono::steady_clock::now();
    best = std::min(best, std::chrono::duration<double, std::nano>(t1 - t0).count() / n);
  }
  return best;
}

void register_testing(nb::module_& m) {
  m.def(
      "bench_radial_solver",
      [](const std::string& name, const CArray<double>& x, const CArray<double>& X,
         const CArray<double>& R, const CArray<double>& t, int iterations) {
        const Points2D xx = read_points2(x, "x");
        const Points3D XX = read_points3(X, "X");
        const RadialPose1D pose = read_pose1d(R, t);
        size_t sink = 0;
        const auto t0 = std::chrono::steady_clock::now();
        if (name == "p5p") {
          std::vector<RadialPose1D> out;
          for (int i = 0; i < iterations; ++i) sink += radial::p5p_radial_1d(xx, XX, &out);
        } else {
          std::vector<RadialCamera> out;
          radial::UpgradeOptions opt;
          const radial::UpgradeSolverFn solve = radial::resolve_upgrade_solver(name, &opt);
          for (int i = 0; i < iterations; ++i) sink += solve(xx, XX, pose, &out, opt);
        }
        const auto t1 = std::chrono::steady_clock::now();
        const double sec = std::chrono::duration<double>(t1 - t0).count() / std::max(iterations, 1);
        return nb::make_tuple(sec, sink);
      },
      nb::arg("solver"), nb::arg("x"), nb::arg("X"), nb::arg("R"), nb::arg("t"),
      nb::arg("iterations") = 10000,
      "Seconds per call of a solver ('p5p' or a solver name of _core.radial_upgrade) in a C++ "
      "loop, and the total "
      "number of solutions returned.");

  m.def(
      "bench_two_view",
      [](const std::string& method, int model, int w, int h, const CArray<double>& params,
         const CArray<double>& E, const CArray<double>& px1, const CArray<double>& px2,
         const ITDOptions& opt, int repeats, bool with_point) {
        const Camera cam = make_colmap_camera(model, w, h, params);
        const Eigen::Matrix3d E12 = read_mat3(E, "E");
        const long n = static_cast<long>(px1.shape(0));
        check_shape(px1, {n, 2}, "px1");
        check_shape(px2, {n, 2}, "px2");
        const auto* a = reinterpret_cast<const Eigen::Vector2d*>(px1.data());
        const auto* b = reinterpret_cast<const Eigen::Vector2d*>(px2.data());
        // Camera 1 at the origin, camera 2 from E only matters through the rays for with_point;
        // use (I, 0) and the pose recovered from E's construction is not needed for timing.
        RayView v1{Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
        RayView v2{Eigen::Matrix3d::Identity(), Eigen::Vector3d(1, 0, 0), Eigen::Vector3d::Zero()};
        volatile double sink = 0.0;
        ITDOptions o = opt;
        double ns = 0.0;
        nb::gil_scoped_release release;
        if (method == "itd_newton" || method == "itd_halley" || method == "itd_quartic" ||
            method == "itd_generic") {
          o.lambda_solver = method == "itd_quartic"  ? LambdaSolver::kQuartic
                            : method == "itd_newton" ? LambdaSolver::kNewton
                                                     : LambdaSolver::kHalley;
          const bool generic = method == "itd_generic";
          ns = time_ns_per_call(n, repeats, [&](int64_t i) {
            const ITDResult r = itd_cameras(cam, cam, E12, a[i], b[i], o, generic);
            double s = r.x1(0);
            if (with_point) {
              v1.ray = r.ray1, v2.ray = r.ray2;
              Eigen::Vector3d X;
              triangulate_two_rays(v1, v2, &X);
              s += X(0);
            }
            sink = sink + s;
          });
        } else if (method == "itd_newton_batch" || method == "itd_halley_batch") {
          o.lambda_solver =
              method == "itd_newton_batch" ? LambdaSolver::kNewton : LambdaSolver::kHalley;
          std::vector<ITDResult> out(n);
          double best = 1e300;
          for (int r = 0; r < repeats; ++r) {
            const auto t0 = std::chrono::steady_clock::now();
            itd_cameras_batch(cam, cam, E12, a, b, static_cast<int>(n), o, out.data());
            double s = 0.0;
            for (long i = 0; i < n; ++i) {
              s += out[i].x1(0);
              if (with_point) {
                v1.ray = out[i].ray1, v2.ray = out[i].ray2;
                Eigen::Vector3d X;
                triangulate_two_rays(v1, v2, &X);
                s += X(0);
              }
            }
            sink = sink + s;
            const auto t1 = std::chrono::steady_clock::now();
            best = std::min(best, std::chrono::duration<double, std::nano>(t1 - t0).count() / n);
          }
          ns = best;
        } else if (method == "lindstrom") {
          ns = time_ns_per_call(n, repeats, [&](int64_t i) {
            Eigen::Vector3d r1, r2;
            lindstrom_cameras(cam, cam, E12, a[i], b[i], &r1, &r2);
            double s = r1(0);
            if (with_point) {
              v1.ray = r1, v2.ray = r2;
              Eigen::Vector3d X;
              triangulate_two_rays(v1, v2, &X);
              s += X(0);
            }
            sink = sink + s;
          });
        } else if (method == "dlt") {
          ns = time_ns_per_call(n, repeats, [&](int64_t i) {
            Eigen::Vector2d uv1, uv2;
            cam_from_img_uv(cam, a[i], &uv1);
            cam_from_img_uv(cam, b[i], &uv2);
            RayView vs[2] = {v1, v2};
            vs[0].ray << uv1, 1.0;
            vs[1].ray << uv2, 1.0;
            Eigen::Vector3d X;
            triangulate_dlt(vs, 2, &X);
            sink = sink + X(0);
          });
        } else {
          throw std::invalid_argument("unknown method " + method);
        }
        return ns;
      },
      nb::arg("method"), nb::arg("model"), nb::arg("width"), nb::arg("height"), nb::arg("params"),
      nb::arg("E12"), nb::arg("px1"), nb::arg("px2"), nb::arg("options"), nb::arg("repeats") = 3,
      nb::arg("with_point") = false,
      "Single-thread ns per point of a two-view method (itd_newton, itd_halley, itd_newton_batch, "
      "itd_halley_batch, itd_quartic, itd_generic, lindstrom, dlt), timed in C++ (best of "
      "`repeats`).");

  m.def(
      "ransac_line_fit",
      [](const CArray<double>& points, double threshold, uint64_t seed, int min_iterations,
         int max_iterations, double confidence, bool lo, bool final_refinement) {
        const auto pts = read_points2(points, "points");
        robust::RansacOptions opt;
        opt.max_error = threshold;
        opt.seed = seed;
        opt.min_iterations = min_iterations;
        opt.max_iterations = max_iterations;
        opt.confidence = confidence;
        opt.lo = lo;
        opt.final_refinement = final_refinement;
        opt.check();
        robust::LineEstimator est(pts);
        Eigen::Vector3d line = Eigen::Vector3d::Zero();
        std::vector<int> inl;
        robust::RansacStats st;
        {
          nb::gil_scoped_release release;
          st = robust::lo_ransac(est, opt, &line, &inl);
        }
        std::vector<char> mask(pts.size(), 0);
        for (int i : inl) mask[i] = 1;
        nb::dict d;
        d["success"] = st.found;
        d["line"] = to_numpy(std::vector<double>{line(0), line(1), line(2)}, {3});
        d["inliers"] = bool_array(mask);
        d["num_inliers"] = st.num_inliers;
        d["inlier_ratio"] = st.inlier_ratio;
        d["iterations"] = st.iterations;
        d["lo_runs"] = st.lo_runs;
        d["refinements"] = st.refinements;
        d["models_evaluated"] = st.models_evaluated;
        d["best_score"] = st.best_score;
        return d;
      },
      nb::arg("points"), nb::arg("threshold"), nb::arg("seed") = 0, nb::arg("min_iterations") = 0,
      nb::arg("max_iterations") = 10000, nb::arg("confidence") = 0.99, nb::arg("lo") = true,
      nb::arg("final_refinement") = true,
      "Test-only: LO-RANSAC 2D line fit (a x + b y + c = 0, a^2 + b^2 = 1; MSAC on the point-line\n"
      "distance; LO = total least squares on the inliers). Returns a dict with line, inliers,\n"
      "num_inliers, inlier_ratio, iterations, lo_runs, refinements, models_evaluated, best_score.");
}

}  // namespace
}  // namespace radsfm::bindings

NB_MODULE(_testing, m) {
  m.doc() =
      "radsfm test- and benchmark-only bindings (not part of the runtime API): "
      "bench_radial_solver and bench_two_view (timing loops of `radsfm bench`), "
      "ransac_line_fit (LO-RANSAC on a 2D line estimator, for the tests of robust/lo_ransac.h)";
  // bench_two_view takes an ITDOptions, a class bound by _core.
  nb::module_::import_("radsfm._core");
  radsfm::bindings::register_testing(m);
}
