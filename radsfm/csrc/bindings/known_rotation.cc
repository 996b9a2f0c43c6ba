// Known-rotation SfM (paper 002): the structured interior point solver of its feasibility LP
// (lp/known_rotation_ipm.h), used by radsfm.known_rotation for lp_method "structured".
#include <nanobind/stl/optional.h>

#include <optional>

#include "bindings/common.h"
#include "lp/known_rotation_ipm.h"
#include "optim/reduced_camera_system.h"

namespace radsfm::bindings {
namespace {

template <typename T>
std::vector<T> copy_array(const CArray<T>& a) {
  return std::vector<T>(a.data(), a.data() + a.size());
}

}  // namespace

void register_known_rotation(nb::module_& m) {
  nb::class_<ReducedCameraSystem>(
      m, "ReducedCameraSystem",
      "Sparse reduced camera system of a bundle adjustment with the points eliminated "
      "(optim/reduced_camera_system.h): S = blockdiag(U) - sum over the pairs of observations "
      "(m, n) of each point of Y_m W_n^T, factorised by a sparse Cholesky on the pattern of "
      "cameras that share points, analysed once.")
      .def(
          "__init__",
          [](ReducedCameraSystem* self, int dc, int dp, int num_cameras, int64_t num_points,
             const CArray<int64_t>& obs_cam, const CArray<int64_t>& obs_point) {
            check_shape(obs_point, {static_cast<long>(obs_cam.size())}, "obs_point");
            new (self) ReducedCameraSystem(dc, dp, num_cameras, num_points, obs_cam.data(),
                                           obs_point.data(), static_cast<int64_t>(obs_cam.size()));
          },
          nb::arg("dc"), nb::arg("dp"), nb::arg("num_cameras"), nb::arg("num_points"),
          nb::arg("obs_cam"), nb::arg("obs_point"),
          "dc unknowns per camera, dp per point; obs_cam / obs_point (M,) per observation.")
      .def_prop_ro("num_blocks", &ReducedCameraSystem::num_blocks)
      .def_prop_ro("num_pairs", &ReducedCameraSystem::num_pairs)
      .def(
          "solve",
          [](ReducedCameraSystem& self, const CArray<double>& U, const CArray<double>& Y,
             const CArray<double>& W, const CArray<double>& rhs) -> std::optional<NpArray<double>> {
            const long ni = self.num_cameras(), mo = static_cast<long>(self.num_observations());
            const long dc = self.camera_unknowns(), dp = self.point_unknowns();
            check_shape(U, {ni, dc, dc}, "U");
            check_shape(Y, {mo, dc, dp}, "Y");
            check_shape(W, {mo, dc, dp}, "W");
            check_shape(rhs, {ni * dc}, "rhs");
            std::vector<double> x(static_cast<size_t>(ni * dc));
            bool ok;
            {
              nb::gil_scoped_release release;
              ok = self.solve(U.data(), Y.data(), W.data(), rhs.data(), x.data());
            }
            if (!ok) return std::nullopt;
            return to_numpy(std::move(x), {static_cast<size_t>(ni * dc)});
          },
          nb::arg("U"), nb::arg("Y"), nb::arg("W"), nb::arg("rhs"),
          "x = S^-1 rhs for U (num_cameras, dc, dc), Y = W V^-1 and W (M, dc, dp) per "
          "observation; None if S is not positive definite.");

  nb::class_<lp::IpmOptions>(m, "IpmOptions",
                             "Settings of known_rotation_lp_ipm (lp/known_rotation_ipm.h).")
      .def(nb::init<>())
      .def_rw("max_iterations", &lp::IpmOptions::max_iterations)
      .def_rw("tolerance", &lp::IpmOptions::tolerance, "Primal / dual residuals and relative gap.")
      .def_rw("verbose", &lp::IpmOptions::verbose, "One line per iteration on stderr.")
      .def_rw("early_stop", &lp::IpmOptions::early_stop,
              "Stop as soon as the multipliers certify s* > 0 (stop_reason 2).")
      .def_rw("mehrotra_start", &lp::IpmOptions::mehrotra_start,
              "Mehrotra's starting point (else: rows 1 inside, uniform multipliers).")
      .def_rw("refinement_steps", &lp::IpmOptions::refinement_steps,
              "Iterative refinement steps of each normal-equations solve (at most).")
      .def_rw("schur", &lp::IpmOptions::schur,
              "Schur complement: 0 auto (cheapest flop estimate), 1 dense on the cameras, 2 "
              "sparse on the cameras, 3 dense on the points (cameras eliminated first).");

  m.def(
      "known_rotation_lp_ipm",
      [](const CArray<double>& Rd, const CArray<int64_t>& cam, const CArray<int64_t>& pt,
         const CArray<double>& A, const CArray<double>& B, const CArray<double>& H,
         const CArray<double>& c, const CArray<bool>& void_obs, int num_cameras, int num_points,
         int gauge, double box, std::optional<int> max_iterations, std::optional<double> tolerance,
         std::optional<bool> verbose, std::optional<bool> early_stop,
         std::optional<int> refinement_steps, const std::optional<lp::IpmOptions>& options, bool l1,
         const std::optional<CArray<double>>& cheir_rhs) {
        check_shape(Rd, {-1, -1, 3}, "Rd");
        const long m = static_cast<long>(Rd.shape(0));
        const long d = static_cast<long>(Rd.shape(1));
        check_shape(cam, {m}, "cam");
        check_shape(pt, {m}, "pt");
        check_shape(A, {m, -1, d}, "A");
        check_shape(B, {m, static_cast<long>(A.shape(1)), d}, "B");
        check_shape(H, {m, d}, "H");
        check_shape(c, {m}, "c");
        check_shape(void_obs, {m}, "void_obs");
        lp::KnownRotationLPData data;
        data.d = static_cast<int>(d);
        data.nc = static_cast<int>(A.shape(1));
        data.num_cameras = num_cameras;
        data.num_points = num_points;
        data.cam = copy_array(cam);
        data.pt = copy_array(pt);
        data.Rd = copy_array(Rd);
        data.A = copy_array(A);
        data.B = copy_array(B);
        data.H = copy_array(H);
        data.gauge = gauge;
        data.box = box;
        data.l1 = l1;
        if (cheir_rhs) {
          check_shape(*cheir_rhs, {m}, "cheir_rhs");
          data.cheir_rhs = copy_array(*cheir_rhs);
        }
        std::vector<uint8_t> vo(m);
        for (long o = 0; o < m; ++o) vo[o] = void_obs.data()[o] ? 1 : 0;
        // Defaults: a default-constructed IpmOptions (lp/known_rotation_ipm.h); options, if given,
        // replaces them and the keywords given override it.
        lp::IpmOptions opt = options ? *options : lp::IpmOptions();
        if (max_iterations) opt.max_iterations = *max_iterations;
        if (tolerance) opt.tolerance = *tolerance;
        if (verbose) opt.verbose = *verbose;
        if (early_stop) opt.early_stop = *early_stop;
        if (refinement_steps) opt.refinement_steps = *refinement_steps;
        lp::IpmResult r;
        {
          nb::gil_scoped_release release;
          r = lp::solve_known_rotation_lp(data, c.data(), vo.data(), opt);
        }
        nb::dict out;
        out["t"] =
            to_numpy(std::move(r.t), {static_cast<size_t>(num_cameras), static_cast<size_t>(d)});
        out["X"] = to_numpy(std::move(r.X), {static_cast<size_t>(num_points), 3});
        out["s"] = r.s;
        out["lam_obs"] = to_numpy(std::move(r.lam_obs), {static_cast<size_t>(m)});
        if (l1) out["slack_obs"] = to_numpy(std::move(r.slack_obs), {static_cast<size_t>(m)});
        out["converged"] = r.converged;
        out["stop_reason"] = r.stop_reason;
        out["lower_bound"] = r.lower_bound;
        out["iterations"] = r.iterations;
        out["sparse_schur"] = r.sparse_schur;
        out["point_schur"] = r.point_schur;
        out["primal_residual"] = r.primal_residual;
        out["dual_residual"] = r.dual_residual;
        out["gap"] = r.gap;
        return out;
      },
      nb::arg("Rd"), nb::arg("cam"), nb::arg("pt"), nb::arg("A"), nb::arg("B"), nb::arg("H"),
      nb::arg("c"), nb::arg("void_obs"), nb::arg("num_cameras"), nb::arg("num_points"),
      nb::arg("gauge"), nb::arg("box"), nb::arg("max_iterations") = nb::none(),
      nb::arg("tolerance") = nb::none(), nb::arg("verbose") = nb::none(),
      nb::arg("early_stop") = nb::none(), nb::arg("refinement_steps") = nb::none(), nb::kw_only(),
      nb::arg("options") = nb::none(), nb::arg("l1") = false, nb::arg("cheir_rhs") = nb::none(),
      "Solve the known-rotation feasibility LP at one eps by the structured interior point "
      "method (Schur complement on the points); returns t, X, s, per-observation multipliers, "
      "convergence flag, iterations and final residuals. Settings: options (an IpmOptions, "
      "default IpmOptions()), overridden by the keywords that are given. cheir_rhs: the "
      "right-hand sides b_o > 0 of the cheirality rows h^T v >= b_o (None: 1). l1: the L1 LP "
      "of outlier removal by duality instead (one slack s_o >= 0 per observation in all its "
      "rows, cheirality rows -h^T v - s_o <= -cheir_rhs_o, minimise sum s_o; s is that sum and "
      "slack_obs the s_o).");
}

}  // namespace radsfm::bindings
