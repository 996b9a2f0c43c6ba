// Radial-distortion absolute pose solvers (paper 001, Larsson et al. ICCV 2019): 1D radial P5P,
// upgrade solvers (t3, f, distortion), the Sturm root finder and the polynomial eigenvalue solver
// (the in-C++ timing loop of the solvers: radsfm._testing).
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <limits>

#include "bindings/common.h"
#include "misc/sturm.h"
#include "solvers/p5p_radial_1d.h"
#include "solvers/pep.h"
#include "solvers/radial_upgrade.h"
#include "solvers/rational_models.h"

namespace radsfm::bindings {
namespace {

using radial::Points2D;
using radial::Points3D;
using radial::RadialCamera;
using radial::RadialPose1D;

NpArray<double> mat_np(const Eigen::Matrix3d& R) {
  std::vector<double> v(9);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) v[3 * r + c] = R(r, c);
  return to_numpy(std::move(v), {3, 3});
}

nb::list poses_to_list(const std::vector<RadialPose1D>& poses) {
  nb::list out;
  for (const auto& p : poses) {
    nb::dict d;
    d["R"] = mat_np(p.R);
    d["t"] = to_numpy(std::vector<double>{p.t(0), p.t(1)}, {2});
    out.append(d);
  }
  return out;
}

nb::list cams_to_list(const std::vector<RadialCamera>& cams) {
  nb::list out;
  for (const auto& c : cams) {
    nb::dict d;
    d["R"] = mat_np(c.R);
    d["t"] = to_numpy(std::vector<double>{c.t(0), c.t(1), c.t(2)}, {3});
    d["f"] = c.f;
    d["model"] = std::string(c.model == radial::RadialModel::kDistortion ? "D" : "U");
    d["mu"] = to_numpy(std::vector<double>(c.mu), {c.mu.size()});
    d["lambda"] = to_numpy(std::vector<double>(c.lambda), {c.lambda.size()});
    out.append(d);
  }
  return out;
}

radial::RadialModel parse_model(const std::string& m) {
  if (m == "D" || m == "d" || m == "distortion") return radial::RadialModel::kDistortion;
  if (m == "U" || m == "u" || m == "undistortion") return radial::RadialModel::kUndistortion;
  throw std::invalid_argument("model must be 'D' or 'U'");
}

}  // namespace

void register_solvers(nb::module_& m) {
  m.def(
      "sturm_real_roots",
      [](const CArray<double>& c, double lo, double hi) {
        if (c.ndim() != 1) throw std::invalid_argument("coefficients must be 1-D");
        std::vector<double> cc(c.data(), c.data() + c.shape(0));
        std::vector<double> r = sturm_real_roots(cc, lo, hi);
        const size_t n = r.size();
        return to_numpy(std::move(r), {n});
      },
      nb::arg("coeffs"), nb::arg("lo") = -std::numeric_limits<double>::infinity(),
      nb::arg("hi") = std::numeric_limits<double>::infinity(),
      "Distinct real roots in (lo, hi] of the polynomial c[0] x^n + ... + c[n] (Sturm bisection + "
      "Newton), sorted.");

  m.def(
      "p5p_radial_1d",
      [](const CArray<double>& x, const CArray<double>& X) {
        const Points2D xx = read_points2(x, "x");
        const Points3D XX = read_points3(X, "X");
        if (xx.size() != XX.size()) throw std::invalid_argument("x and X differ in length");
        std::vector<RadialPose1D> out;
        radial::p5p_radial_1d(xx, XX, &out);
        return poses_to_list(out);
      },
      nb::arg("x"), nb::arg("X"),
      "Minimal 1D radial camera from 5 correspondences (x centred/scaled, X world): list of "
      "{R, t (t1, t2)}; handles planar scenes.");

  m.def(
      "p5p_radial_1d_nonminimal",
      [](const CArray<double>& x, const CArray<double>& X, int refine_iterations) {
        const Points2D xx = read_points2(x, "x");
        const Points3D XX = read_points3(X, "X");
        if (xx.size() != XX.size()) throw std::invalid_argument("x and X differ in length");
        std::vector<RadialPose1D> out;
        radial::p5p_radial_1d_nonminimal(xx, XX, &out, refine_iterations);
        return poses_to_list(out);
      },
      nb::arg("x"), nb::arg("X"), nb::arg("refine_iterations") = 10,
      "Least-squares 1D radial camera from N >= 5 correspondences, sorted by angular cost.");

  m.def(
      "radial_upgrade",
      [](const std::string& name, const CArray<double>& x, const CArray<double>& X,
         const CArray<double>& R, const CArray<double>& t, double damping, int polish) {
        const Points2D xx = read_points2(x, "x");
        const Points3D XX = read_points3(X, "X");
        if (xx.size() != XX.size()) throw std::invalid_argument("x and X differ in length");
        radial::UpgradeOptions opt;
        opt.damping = damping;
        opt.polish_iterations = polish;
        std::vector<RadialCamera> out;
        radial::run_upgrade_solver(name, xx, XX, read_pose1d(R, t), opt, &out);
        return cams_to_list(out);
      },
      nb::arg("solver"), nb::arg("x"), nb::arg("X"), nb::arg("R"), nb::arg("t"),
      nb::arg("damping") = 0.0, nb::arg("polish_iterations") = 5,
      "Upgrade a 1D radial pose (R, t1, t2) to a full camera: solver = a code of rational_models() "
      "(case-insensitive, e.g. 'd20'), optionally with the suffix '_pep' (solved as the polynomial "
      "eigenvalue problem (14), e.g. 'd30_pep'; 'd33' always is). Returns a list of {R, t (3,), f, "
      "model, mu, lambda}.");

  m.def(
      "radial_upgrade_generic",
      [](const std::string& model, int np, int nd, const CArray<double>& x, const CArray<double>& X,
         const CArray<double>& R, const CArray<double>& t, double damping, int polish) {
        const Points2D xx = read_points2(x, "x");
        const Points3D XX = read_points3(X, "X");
        if (xx.size() != XX.size()) throw std::invalid_argument("x and X differ in length");
        radial::UpgradeOptions opt;
        opt.damping = damping;
        opt.polish_iterations = polish;
        std::vector<RadialCamera> out;
        radial::upgrade_rational(parse_model(model), np, nd, xx, XX, read_pose1d(R, t), &out, opt);
        return cams_to_list(out);
      },
      nb::arg("model"), nb::arg("np"), nb::arg("nd"), nb::arg("x"), nb::arg("X"), nb::arg("R"),
      nb::arg("t"), nb::arg("damping") = 0.0, nb::arg("polish_iterations") = 5,
      "Generic univariate hidden-variable upgrade for U(np, nd) / D(np, nd) (eliminated matrix at "
      "most 4x4).");

  m.def(
      "solve_pep_real",
      [](const std::vector<CArray<double>>& coeffs, double imag_tol, bool balance) {
        std::vector<Eigen::MatrixXd> A;
        for (const auto& c : coeffs) {
          if (c.ndim() != 2 || c.shape(0) != c.shape(1))
            throw std::invalid_argument("coefficients must be square 2-D arrays");
          Eigen::MatrixXd M(c.shape(0), c.shape(1));
          const size_t nn = c.shape(1);
          for (size_t i = 0; i < c.shape(0); ++i)
            for (size_t j = 0; j < nn; ++j) M(i, j) = c.data()[i * nn + j];
          A.push_back(M);
        }
        PepOptions opt;
        opt.imag_tol = imag_tol;
        opt.balance = balance;
        std::vector<double> t;
        std::vector<Eigen::VectorXd> v;
        PepStats st;
        solve_pep_real(A, &t, &v, opt, &st);
        nb::list vs;
        for (const auto& vi : v) {
          std::vector<double> vv(vi.data(), vi.data() + vi.size());
          const size_t k = vv.size();
          vs.append(to_numpy(std::move(vv), {k}));
        }
        const size_t nt = t.size();
        return nb::make_tuple(to_numpy(std::move(t), {nt}), vs, st.size, st.path);
      },
      nb::arg("coeffs"), nb::arg("imag_tol") = 1e-8, nb::arg("balance") = true,
      "Real solutions of sum_k t^k A_k v = 0 (coeffs = [A_0, A_1, ...], square; balance: of the "
      "companion matrix): returns (t sorted, "
      "list of unit v, size of the linearisation, path: 0 eig, 1 reversed eig, 2 QZ).");
}

}  // namespace radsfm::bindings
