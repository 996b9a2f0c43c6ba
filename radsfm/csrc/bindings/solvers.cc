// Radial-distortion absolute pose solvers (paper 001, Larsson et al. ICCV 2019): 1D radial P5P,
// upgrade solvers (t3, f, distortion), the Sturm root finder, and in-C++ timing loops.
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <chrono>
#include <limits>

#include "bindings/common.h"
#include "misc/sturm.h"
#include "solvers/p5p_radial_1d.h"
#include "solvers/radial_upgrade.h"
#include "solvers/upgrade_d10.h"
#include "solvers/upgrade_d20.h"
#include "solvers/upgrade_d30.h"
#include "solvers/upgrade_d33.h"
#include "solvers/pep.h"
#include "solvers/upgrade_u01.h"
#include "solvers/upgrade_u02.h"
#include "solvers/upgrade_u03.h"
#include "solvers/upgrade_u10.h"

namespace radsfm::bindings {
namespace {

using radial::Points2D;
using radial::Points3D;
using radial::RadialCamera;
using radial::RadialPose1D;

Points2D points2(const CArray<double>& a) {
  check_shape(a, {-1, 2}, "x");
  Points2D p(a.shape(0));
  for (size_t i = 0; i < p.size(); ++i) p[i] << a.data()[2 * i], a.data()[2 * i + 1];
  return p;
}

Points3D points3(const CArray<double>& a) {
  check_shape(a, {-1, 3}, "X");
  Points3D p(a.shape(0));
  for (size_t i = 0; i < p.size(); ++i)
    p[i] << a.data()[3 * i], a.data()[3 * i + 1], a.data()[3 * i + 2];
  return p;
}

RadialPose1D pose1d(const CArray<double>& R, const CArray<double>& t) {
  check_shape(R, {3, 3}, "R");
  if (t.ndim() != 1 || t.shape(0) < 2) throw std::invalid_argument("t must have shape (2,) or (3,)");
  RadialPose1D p;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) p.R(r, c) = R.data()[3 * r + c];
  p.t << t.data()[0], t.data()[1];
  return p;
}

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

int run_upgrade(const std::string& name, const Points2D& x, const Points3D& X,
                const RadialPose1D& pose, const radial::UpgradeOptions& opt,
                std::vector<RadialCamera>* out) {
  if (name == "u01") return radial::upgrade_u01(x, X, pose, out, opt.damping);
  if (name == "u10") return radial::upgrade_u10(x, X, pose, out, opt);
  if (name == "d10") return radial::upgrade_d10(x, X, pose, out, opt);
  if (name == "d20") return radial::upgrade_d20(x, X, pose, out, opt);
  if (name == "d30") return radial::upgrade_d30(x, X, pose, out, opt);
  if (name == "d30_pep") {
    radial::UpgradeOptions o = opt;
    o.use_pep = true;
    return radial::upgrade_d30(x, X, pose, out, o);
  }
  if (name == "d33") return radial::upgrade_d33(x, X, pose, out, opt);
  if (name == "u02") return radial::upgrade_u02(x, X, pose, out, opt);
  if (name == "u03") return radial::upgrade_u03(x, X, pose, out, opt);
  throw std::invalid_argument("unknown upgrade solver " + name);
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
        const Points2D xx = points2(x);
        const Points3D XX = points3(X);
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
        const Points2D xx = points2(x);
        const Points3D XX = points3(X);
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
        const Points2D xx = points2(x);
        const Points3D XX = points3(X);
        if (xx.size() != XX.size()) throw std::invalid_argument("x and X differ in length");
        radial::UpgradeOptions opt;
        opt.damping = damping;
        opt.polish_iterations = polish;
        std::vector<RadialCamera> out;
        run_upgrade(name, xx, XX, pose1d(R, t), opt, &out);
        return cams_to_list(out);
      },
      nb::arg("solver"), nb::arg("x"), nb::arg("X"), nb::arg("R"), nb::arg("t"),
      nb::arg("damping") = 0.0, nb::arg("polish_iterations") = 5,
      "Upgrade a 1D radial pose (R, t1, t2) to a full camera: solver in {'u01', 'u02', 'u03', "
      "'u10', 'd10', 'd20', 'd30', 'd30_pep' (D(3,0) via the PEP (14)), 'd33' (PEP)}. Returns a list of {R, t (3,), f, model, mu, lambda}.");

  m.def(
      "radial_upgrade_generic",
      [](const std::string& model, int np, int nd, const CArray<double>& x,
         const CArray<double>& X, const CArray<double>& R, const CArray<double>& t,
         double damping, int polish) {
        const Points2D xx = points2(x);
        const Points3D XX = points3(X);
        if (xx.size() != XX.size()) throw std::invalid_argument("x and X differ in length");
        radial::UpgradeOptions opt;
        opt.damping = damping;
        opt.polish_iterations = polish;
        std::vector<RadialCamera> out;
        radial::upgrade_rational(parse_model(model), np, nd, xx, XX, pose1d(R, t), &out, opt);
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

  m.def(
      "bench_radial_solver",
      [](const std::string& name, const CArray<double>& x, const CArray<double>& X,
         const CArray<double>& R, const CArray<double>& t, int iterations) {
        const Points2D xx = points2(x);
        const Points3D XX = points3(X);
        const RadialPose1D pose = pose1d(R, t);
        size_t sink = 0;
        const auto t0 = std::chrono::steady_clock::now();
        if (name == "p5p") {
          std::vector<RadialPose1D> out;
          for (int i = 0; i < iterations; ++i) sink += radial::p5p_radial_1d(xx, XX, &out);
        } else {
          std::vector<RadialCamera> out;
          radial::UpgradeOptions opt;
          for (int i = 0; i < iterations; ++i) sink += run_upgrade(name, xx, XX, pose, opt, &out);
        }
        const auto t1 = std::chrono::steady_clock::now();
        const double sec = std::chrono::duration<double>(t1 - t0).count() / std::max(iterations, 1);
        return nb::make_tuple(sec, sink);
      },
      nb::arg("solver"), nb::arg("x"), nb::arg("X"), nb::arg("R"), nb::arg("t"),
      nb::arg("iterations") = 10000,
      "Seconds per call of a solver ('p5p' or an upgrade name) in a C++ loop, and the total "
      "number of solutions returned.");
}

}  // namespace radsfm::bindings
