// Triangulation: ITD (division and generic), Lindstrom's niter2, DLT/midpoint, the multi-view track
// triangulator, reprojection errors (the timing loops of `radsfm bench`: radsfm._testing).
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include "bindings/common.h"
#include "misc/univariate.h"
#include "triangulation/itd.h"
#include "triangulation/lindstrom.h"
#include "triangulation/linear.h"
#include "triangulation/track_triangulator.h"

namespace radsfm::bindings {
namespace {

ViewSet make_views(const CArray<int32_t>& model_ids, const CArray<int32_t>& widths,
                   const CArray<int32_t>& heights, const CArray<double>& params,
                   const CArray<int32_t>& image_camera, const CArray<double>& R,
                   const CArray<double>& t) {
  const long nc = static_cast<long>(model_ids.shape(0));
  check_shape(widths, {nc}, "widths");
  check_shape(heights, {nc}, "heights");
  check_shape(params, {nc, kMaxCameraParams}, "params");
  const long ni = static_cast<long>(image_camera.shape(0));
  check_shape(R, {ni, 3, 3}, "R");
  check_shape(t, {ni, 3}, "t");
  ViewSet v;
  for (long c = 0; c < nc; ++c) {
    const int id = model_ids.data()[c];
    if (!camera_model_supported(id))
      throw std::invalid_argument("unsupported camera model id " + std::to_string(id));
    Camera cam;
    cam.model_id = static_cast<CameraModelId>(id);
    cam.width = widths.data()[c];
    cam.height = heights.data()[c];
    for (int k = 0; k < kMaxCameraParams; ++k)
      cam.params[k] = params.data()[c * kMaxCameraParams + k];
    v.cameras.push_back(cam);
  }
  for (long i = 0; i < ni; ++i) {
    const int c = image_camera.data()[i];
    if (c < 0 || c >= nc) throw std::invalid_argument("image_camera index out of range");
    v.image_camera.push_back(c);
    Eigen::Matrix3d Ri;
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < 3; ++k) Ri(r, k) = R.data()[9 * i + 3 * r + k];
    v.R.push_back(Ri);
    v.t.emplace_back(t.data()[3 * i], t.data()[3 * i + 1], t.data()[3 * i + 2]);
  }
  return v;
}

// Checks the offsets and observation images of tracks [begin, end) (all tracks by default): a
// chunked caller pays for its chunk only.
TrackSet make_tracks(const ViewSet& v, const CArray<int64_t>& offsets,
                     const CArray<int32_t>& obs_image, const CArray<double>& obs_xy,
                     int64_t begin = 0, int64_t end = -1) {
  if (offsets.ndim() != 1 || offsets.shape(0) < 1)
    throw std::invalid_argument("offsets must be a 1-d array of num_tracks + 1 entries");
  const long m = static_cast<long>(obs_image.shape(0));
  check_shape(obs_xy, {m, 2}, "obs_xy");
  TrackSet t;
  t.offsets = offsets.data();
  t.num_tracks = static_cast<int64_t>(offsets.shape(0)) - 1;
  t.obs_image = obs_image.data();
  t.obs_xy = obs_xy.data();
  if (t.offsets[0] != 0 || t.offsets[t.num_tracks] != m)
    throw std::invalid_argument("offsets must start at 0 and end at the number of observations");
  if (end < 0) end = t.num_tracks;
  if (begin < 0 || end > t.num_tracks || begin > end)
    throw std::invalid_argument("track range out of bounds");
  for (int64_t k = begin; k < end; ++k)
    if (t.offsets[k + 1] < t.offsets[k]) throw std::invalid_argument("offsets must not decrease");
  if (t.offsets[begin] < 0 || t.offsets[end] > m)
    throw std::invalid_argument("offsets out of range of the observations");
  for (int64_t o = t.offsets[begin]; o < t.offsets[end]; ++o)
    if (obs_image.data()[o] < 0 || obs_image.data()[o] >= v.num_images())
      throw std::invalid_argument("obs_image index out of range");
  return t;
}

}  // namespace

void register_triangulation(nb::module_& m) {
  nb::class_<ITDOptions>(m, "ITDOptions")
      .def(nb::init<>())
      .def_rw("eps1", &ITDOptions::eps1)
      .def_rw("eps2", &ITDOptions::eps2)
      .def_rw("max_iterations", &ITDOptions::max_iterations)
      .def_prop_rw(
          "lambda_solver",
          [](const ITDOptions& o) {
            return o.lambda_solver == LambdaSolver::kQuartic  ? "quartic"
                   : o.lambda_solver == LambdaSolver::kNewton ? "newton"
                                                              : "halley";
          },
          [](ITDOptions& o, const std::string& s) {
            if (s == "halley")
              o.lambda_solver = LambdaSolver::kHalley;
            else if (s == "newton")
              o.lambda_solver = LambdaSolver::kNewton;
            else if (s == "quartic")
              o.lambda_solver = LambdaSolver::kQuartic;
            else
              throw std::invalid_argument(
                  "itd.lambda_solver must be 'halley', 'newton' or 'quartic'");
          })
      .def_rw("max_newton_iterations", &ITDOptions::max_newton_iterations)
      .def("check", &ITDOptions::check);

  nb::class_<TrackTriangulationOptions>(m, "TrackTriangulationOptions")
      .def(nb::init<>())
      .def_prop_rw(
          "method",
          [](const TrackTriangulationOptions& o) {
            return o.method == TriangulationMethod::kITD         ? "itd"
                   : o.method == TriangulationMethod::kLindstrom ? "lindstrom"
                                                                 : "dlt";
          },
          [](TrackTriangulationOptions& o, const std::string& s) {
            if (s == "itd")
              o.method = TriangulationMethod::kITD;
            else if (s == "lindstrom")
              o.method = TriangulationMethod::kLindstrom;
            else if (s == "dlt")
              o.method = TriangulationMethod::kDLT;
            else
              throw std::invalid_argument("method must be one of itd, lindstrom, dlt");
          })
      .def_rw("itd", &TrackTriangulationOptions::itd)
      .def_rw("max_error_px", &TrackTriangulationOptions::max_error_px)
      .def_rw("min_tri_angle_deg", &TrackTriangulationOptions::min_tri_angle_deg)
      .def_rw("refine", &TrackTriangulationOptions::refine)
      .def_rw("max_pairs", &TrackTriangulationOptions::max_pairs)
      .def_rw("lo_candidates", &TrackTriangulationOptions::lo_candidates)
      .def_rw("lo_iterations", &TrackTriangulationOptions::lo_iterations)
      .def_rw("min_pairs", &TrackTriangulationOptions::min_pairs)
      .def_rw("confidence", &TrackTriangulationOptions::confidence)
      .def_rw("prefer_inliers", &TrackTriangulationOptions::prefer_inliers)
      .def_rw("force_generic_itd", &TrackTriangulationOptions::force_generic_itd)
      .def_rw("seed", &TrackTriangulationOptions::seed)
      .def_rw("num_threads", &TrackTriangulationOptions::num_threads)
      .def_prop_rw(
          "refine_max_iterations",
          [](const TrackTriangulationOptions& o) { return o.refinement.max_iterations; },
          [](TrackTriangulationOptions& o, int v) { o.refinement.max_iterations = v; })
      .def_prop_rw(
          "refine_step_tolerance",
          [](const TrackTriangulationOptions& o) { return o.refinement.step_tolerance; },
          [](TrackTriangulationOptions& o, double v) { o.refinement.step_tolerance = v; })
      .def_prop_rw(
          "refine_cost_tolerance",
          [](const TrackTriangulationOptions& o) { return o.refinement.cost_tolerance; },
          [](TrackTriangulationOptions& o, double v) { o.refinement.cost_tolerance = v; })
      .def("check", &TrackTriangulationOptions::check);

  m.def(
      "track_status_names",
      [] {
        return std::vector<std::string>(std::begin(kTrackStatusNames), std::end(kTrackStatusNames));
      },
      "Names of the track triangulator's status codes (the status array of triangulate_tracks), "
      "indexed by the code: 0 'ok', 1 'too_short', ...");

  m.def(
      "solve_quartic_real",
      [](double a, double b, double c, double d, double e) {
        double r[4];
        const int n = solve_quartic_real(a, b, c, d, e, r);
        return std::vector<double>(r, r + n);
      },
      nb::arg("a"), nb::arg("b"), nb::arg("c"), nb::arg("d"), nb::arg("e"),
      "Real roots of a x^4 + b x^3 + c x^2 + d x + e (closed form, Newton-polished).");

  m.def(
      "itd_division",
      [](const CArray<double>& F, const CArray<double>& x1, const CArray<double>& x2,
         const CArray<double>& coeffs, const ITDOptions& opt) {
        check_shape(F, {-1, 3, 3}, "F");
        const long n = static_cast<long>(F.shape(0));
        check_shape(x1, {n, 2}, "x1");
        check_shape(x2, {n, 2}, "x2");
        check_shape(coeffs, {n, 4}, "coeffs");
        opt.check();
        std::vector<double> c1(2 * n), c2(2 * n), cost(n);
        std::vector<int32_t> iters(n), status(n);
        {
          nb::gil_scoped_release release;
          for (long i = 0; i < n; ++i) {
            Eigen::Matrix3d Fi;
            for (int r = 0; r < 9; ++r) Fi(r / 3, r % 3) = F.data()[9 * i + r];
            const double* c = coeffs.data() + 4 * i;
            const ITDResult res =
                itd_division(Fi, Eigen::Vector2d(x1.data()[2 * i], x1.data()[2 * i + 1]),
                             Eigen::Vector2d(x2.data()[2 * i], x2.data()[2 * i + 1]), c[0], c[1],
                             c[2], c[3], opt);
            c1[2 * i] = res.x1(0), c1[2 * i + 1] = res.x1(1);
            c2[2 * i] = res.x2(0), c2[2 * i + 1] = res.x2(1);
            cost[i] = res.cost, iters[i] = res.iterations, status[i] = static_cast<int>(res.status);
          }
        }
        const size_t N = static_cast<size_t>(n);
        nb::dict d;
        d["x1"] = to_numpy(std::move(c1), {N, 2});
        d["x2"] = to_numpy(std::move(c2), {N, 2});
        d["cost"] = to_numpy(std::move(cost), {N});
        d["iterations"] = to_numpy(std::move(iters), {N});
        d["status"] = to_numpy(std::move(status), {N});
        return d;
      },
      nb::arg("F"), nb::arg("x1"), nb::arg("x2"), nb::arg("coeffs"), nb::arg("options"),
      "ITD for the division model u(x) = [x, y, 1 + a x^2 + b y^2] on N instances; coeffs rows are "
      "(a1, b1, a2, b2). status: 0 converged, 1 max iterations, 2 failed.");

  m.def(
      "itd_cameras",
      [](int model1, int w1, int h1, const CArray<double>& p1, int model2, int w2, int h2,
         const CArray<double>& p2, const CArray<double>& E, const CArray<double>& px1,
         const CArray<double>& px2, const ITDOptions& opt, bool force_generic,
         const std::string& method, bool batch) {
        const Camera c1 = make_colmap_camera(model1, w1, h1, p1),
                     c2 = make_colmap_camera(model2, w2, h2, p2);
        const Eigen::Matrix3d E12 = read_mat3(E, "E");
        const long n = static_cast<long>(px1.shape(0));
        check_shape(px1, {n, 2}, "px1");
        check_shape(px2, {n, 2}, "px2");
        opt.check();
        if (method != "itd" && method != "lindstrom")
          throw std::invalid_argument("method must be 'itd' or 'lindstrom'");
        std::vector<double> x1(2 * n), x2(2 * n), r1(3 * n), r2(3 * n), cost(n);
        std::vector<int32_t> iters(n), status(n);
        {
          nb::gil_scoped_release release;
          std::vector<ITDResult> batched;
          if (method == "itd" && batch) {
            batched.resize(n);
            itd_cameras_batch(c1, c2, E12, reinterpret_cast<const Eigen::Vector2d*>(px1.data()),
                              reinterpret_cast<const Eigen::Vector2d*>(px2.data()),
                              static_cast<int>(n), opt, batched.data(), force_generic);
          }
          for (long i = 0; i < n; ++i) {
            const Eigen::Vector2d a(px1.data()[2 * i], px1.data()[2 * i + 1]);
            const Eigen::Vector2d b(px2.data()[2 * i], px2.data()[2 * i + 1]);
            ITDResult res;
            if (method == "itd" && batch) {
              res = batched[i];
            } else if (method == "itd") {
              res = itd_cameras(c1, c2, E12, a, b, opt, force_generic);
            } else {
              res.status = lindstrom_cameras(c1, c2, E12, a, b, &res.ray1, &res.ray2)
                               ? ITDStatus::kConverged
                               : ITDStatus::kFailed;
              res.iterations = 2;
              Eigen::Vector2d q1, q2;
              if (res.status == ITDStatus::kConverged &&
                  img_from_cam_uv(c1, res.ray1.head<2>(), &q1) &&
                  img_from_cam_uv(c2, res.ray2.head<2>(), &q2)) {
                res.x1 = q1, res.x2 = q2;
                res.cost = (q1 - a).squaredNorm() + (q2 - b).squaredNorm();
              }
            }
            for (int k = 0; k < 2; ++k) x1[2 * i + k] = res.x1(k), x2[2 * i + k] = res.x2(k);
            for (int k = 0; k < 3; ++k) r1[3 * i + k] = res.ray1(k), r2[3 * i + k] = res.ray2(k);
            cost[i] = res.cost, iters[i] = res.iterations, status[i] = static_cast<int>(res.status);
          }
        }
        const size_t N = static_cast<size_t>(n);
        nb::dict d;
        d["x1"] = to_numpy(std::move(x1), {N, 2});
        d["x2"] = to_numpy(std::move(x2), {N, 2});
        d["ray1"] = to_numpy(std::move(r1), {N, 3});
        d["ray2"] = to_numpy(std::move(r2), {N, 3});
        d["cost"] = to_numpy(std::move(cost), {N});
        d["iterations"] = to_numpy(std::move(iters), {N});
        d["status"] = to_numpy(std::move(status), {N});
        return d;
      },
      nb::arg("model1"), nb::arg("width1"), nb::arg("height1"), nb::arg("params1"),
      nb::arg("model2"), nb::arg("width2"), nb::arg("height2"), nb::arg("params2"), nb::arg("E12"),
      nb::arg("px1"), nb::arg("px2"), nb::arg("options"), nb::arg("force_generic") = false,
      nb::arg("method") = "itd", nb::arg("batch") = true,
      "Two-view correction of N pixel pairs between two COLMAP cameras with uvh1^T E12 uvh2 = 0: "
      "ITD (distorted-image optimum) or Lindstrom's niter2 on undistorted points. batch=True runs "
      "ITD in lock-step lanes (same results to round-off, faster).");

  m.def(
      "lindstrom_niter2",
      [](const CArray<double>& F, const CArray<double>& x1, const CArray<double>& x2) {
        const Eigen::Matrix3d Fm = read_mat3(F, "F");
        const long n = static_cast<long>(x1.shape(0));
        check_shape(x1, {n, 2}, "x1");
        check_shape(x2, {n, 2}, "x2");
        std::vector<double> c1(2 * n), c2(2 * n);
        std::vector<uint8_t> ok(n);
        for (long i = 0; i < n; ++i) {
          Eigen::Vector2d a, b;
          ok[i] = lindstrom_niter2(Fm, Eigen::Vector2d(x1.data()[2 * i], x1.data()[2 * i + 1]),
                                   Eigen::Vector2d(x2.data()[2 * i], x2.data()[2 * i + 1]), &a, &b);
          c1[2 * i] = a(0), c1[2 * i + 1] = a(1), c2[2 * i] = b(0), c2[2 * i + 1] = b(1);
        }
        const size_t N = static_cast<size_t>(n);
        return nb::make_tuple(to_numpy(std::move(c1), {N, 2}), to_numpy(std::move(c2), {N, 2}),
                              to_numpy(std::move(ok), {N}));
      },
      nb::arg("F"), nb::arg("x1"), nb::arg("x2"),
      "Lindstrom's niter2 for pinhole points with [x1;1]^T F [x2;1] = 0.");

  auto linear = [](bool dlt) {
    return [dlt](const CArray<double>& R, const CArray<double>& t,
                 const CArray<double>& rays) -> nb::object {
      const long n = static_cast<long>(R.shape(0));
      check_shape(R, {n, 3, 3}, "R");
      check_shape(t, {n, 3}, "t");
      check_shape(rays, {n, 3}, "rays");
      std::vector<RayView> v(n);
      for (long i = 0; i < n; ++i) {
        for (int r = 0; r < 9; ++r) v[i].R(r / 3, r % 3) = R.data()[9 * i + r];
        for (int k = 0; k < 3; ++k)
          v[i].t(k) = t.data()[3 * i + k], v[i].ray(k) = rays.data()[3 * i + k];
      }
      Eigen::Vector3d X;
      const bool ok = dlt ? triangulate_dlt(v.data(), static_cast<int>(n), &X)
                          : triangulate_midpoint(v.data(), static_cast<int>(n), &X);
      if (!ok) return nb::none();
      std::vector<double> out = {X(0), X(1), X(2)};
      return nb::cast(to_numpy(std::move(out), {3}));
    };
  };
  m.def("triangulate_dlt", linear(true), nb::arg("R"), nb::arg("t"), nb::arg("rays"),
        "Linear (DLT) triangulation from cam_from_world poses and camera-frame rays; None if "
        "degenerate.");
  m.def("triangulate_midpoint", linear(false), nb::arg("R"), nb::arg("t"), nb::arg("rays"),
        "Midpoint triangulation; None if degenerate.");

  nb::class_<ViewSet>(m, "ViewSet")
      .def(
          "__init__",
          [](ViewSet* self, const CArray<int32_t>& model_ids, const CArray<int32_t>& widths,
             const CArray<int32_t>& heights, const CArray<double>& params,
             const CArray<int32_t>& image_camera, const CArray<double>& R,
             const CArray<double>& t) {
            new (self) ViewSet(make_views(model_ids, widths, heights, params, image_camera, R, t));
          },
          nb::arg("model_ids"), nb::arg("widths"), nb::arg("heights"), nb::arg("params"),
          nb::arg("image_camera"), nb::arg("R"), nb::arg("t"),
          "Cameras (C,) with params (C, 16) padded, and per image its camera index and "
          "cam_from_world R (I,3,3), t (I,3).")
      .def_prop_ro("num_images", &ViewSet::num_images)
      .def(
          "project",
          [](const ViewSet& v, int image, const CArray<double>& X) {
            if (image < 0 || image >= v.num_images())
              throw std::invalid_argument("image index out of range");
            const long n = static_cast<long>(X.shape(0));
            check_shape(X, {n, 3}, "X");
            const ViewKernel k = v.kernels()[image];
            std::vector<double> px(2 * n, NAN), J(6 * n, NAN);
            std::vector<uint8_t> valid(n, 0);
            for (long i = 0; i < n; ++i) {
              const Eigen::Vector3d Xi(X.data()[3 * i], X.data()[3 * i + 1], X.data()[3 * i + 2]);
              Eigen::Vector2d p;
              Eigen::Matrix<double, 2, 3, Eigen::RowMajor> JR;
              if (!k.camera.project(k.R, k.t, Xi, &p, &JR)) continue;
              for (int c = 0; c < 2; ++c) px[2 * i + c] = p(c);
              for (int c = 0; c < 6; ++c) J[6 * i + c] = JR(c / 3, c % 3);
              valid[i] = 1;
            }
            const size_t m = static_cast<size_t>(n);
            return nb::make_tuple(to_numpy(std::move(px), {m, 2}),
                                  to_numpy(std::move(J), {m, 2, 3}),
                                  to_numpy(std::move(valid), {m}));
          },
          nb::arg("image"), nb::arg("X"),
          "The inner loops' projection (ViewKernel: the camera model resolved once) of world "
          "points "
          "X (N,3) into an image: pixels (N,2), d pixel / d X (N,2,3) and valid (N,) (NaN where "
          "invalid).")
      .def(
          "triangulate_tracks",
          [](const ViewSet& v, const CArray<int64_t>& offsets, const CArray<int32_t>& obs_image,
             const CArray<double>& obs_xy, int64_t begin, int64_t end,
             const TrackTriangulationOptions& opt) {
            // Checks, and the outputs, for the requested range only.
            if (offsets.ndim() == 1 && (begin < 0 || end >= offsets.shape(0) || begin > end))
              throw std::invalid_argument("track range out of bounds");
            const TrackSet tracks = make_tracks(v, offsets, obs_image, obs_xy, begin, end);
            opt.check();
            const size_t nt = static_cast<size_t>(end - begin);
            const int64_t o0 = tracks.offsets[begin], o1 = tracks.offsets[end];
            const size_t no = static_cast<size_t>(o1 - o0);
            std::vector<double> xyz(3 * nt), err(no);
            std::vector<int8_t> status(nt);
            std::vector<uint8_t> inl(no);
            TrackTriangulationStats st;
            {
              nb::gil_scoped_release release;
              TrackTriangulationOutput out{xyz.data(), status.data(), inl.data(), err.data()};
              st = triangulate_tracks(v, tracks, begin, end, opt, out);
            }
            nb::dict d;
            d["xyz"] = to_numpy(std::move(xyz), {nt, 3});
            d["status"] = to_numpy(std::move(status), {nt});
            d["inlier"] = to_numpy(std::move(inl), {no});
            d["error"] = to_numpy(std::move(err), {no});
            d["itd_iteration_histogram"] = st.itd_iteration_histogram;
            d["itd_calls"] = st.itd_calls;
            d["itd_not_converged"] = st.itd_not_converged;
            d["itd_failed"] = st.itd_failed;
            d["hypotheses"] = st.hypotheses;
            d["rejected_cheirality"] = st.rejected_cheirality;
            d["rejected_angle"] = st.rejected_angle;
            d["scored"] = st.scored;
            d["lo_runs"] = st.lo_runs;
            d["final_refinements"] = st.final_refinements;
            d["lm_runs"] = st.lm_runs;
            d["lm_evaluations"] = st.lm_evaluations;
            return d;
          },
          nb::arg("offsets"), nb::arg("obs_image"), nb::arg("obs_xy"), nb::arg("begin"),
          nb::arg("end"), nb::arg("options"),
          "Robust re-triangulation of tracks [begin, end). Returns per-track xyz and status "
          "(0 ok, 1 too short, 2 no valid pair, 3 too few inliers, 4 small angle, 5 refine failed) "
          "and per-observation inlier flags and reprojection errors for that range, and counters: "
          "itd_calls, hypotheses, scored, lo_runs, final_refinements, lm_runs, lm_evaluations, "
          "...")
      .def(
          "reprojection_errors",
          [](const ViewSet& v, const CArray<int64_t>& offsets, const CArray<int32_t>& obs_image,
             const CArray<double>& obs_xy, const CArray<double>& xyz, int threads) {
            const TrackSet tracks = make_tracks(v, offsets, obs_image, obs_xy);
            check_shape(xyz, {static_cast<long>(tracks.num_tracks), 3}, "xyz");
            std::vector<double> err(obs_image.shape(0));
            {
              nb::gil_scoped_release release;
              track_reprojection_errors(v, tracks, xyz.data(), threads, err.data());
            }
            return to_numpy(std::move(err), {static_cast<size_t>(obs_image.shape(0))});
          },
          nb::arg("offsets"), nb::arg("obs_image"), nb::arg("obs_xy"), nb::arg("xyz"),
          nb::arg("threads") = 0,
          "Distorted reprojection error (px) per observation; inf if behind the camera.");
}

}  // namespace radsfm::bindings
