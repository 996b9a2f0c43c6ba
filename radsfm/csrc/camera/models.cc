// COLMAP camera models (see camera/models.h). Written against COLMAP 4.2.1's
// src/colmap/sensor/models.h and verified numerically against pycolmap 4.2.1
// (tests/test_cameras.py).
//
// Every model is a struct with
//   kId, kName, kNumParams, kNumFocal (1: f, cx, cy, ...; 2: fx, fy, cx, cy, ...), kFisheye,
//   distort<T, P>(k, u, v, &x, &y)   undistorted -> distorted coordinates, k = the extra params,
//   undistort(k, x, y, &u, &v)       its inverse (closed form, or Newton with the exact Jacobian).
// "Coordinates" are normalised uv for the perspective models and COLMAP's fisheye coordinates
// uv * atan(|uv|) / |uv| for the fisheye ones (kFisheye). T is double or Dual<N>, P (params) double
// or the same Dual<N>, so one template gives the value and (through dual numbers) every Jacobian.
#include "camera/models.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <type_traits>

#include "misc/dual.h"

namespace radsfm {
namespace {

using std::atan;
using std::sqrt;
using std::tan;

constexpr double kEps = std::numeric_limits<double>::epsilon();
constexpr int kMaxIterations = 100;  // as COLMAP's IterativeUndistortion

// ---------------------------------------------------------------------------------------------
// Iterative undistortion. Both solvers start at the distorted point and limit the step to COLMAP's
// trust region (|step| <= max(0.1 |x|, 0.1)) so that they converge to the same root as COLMAP, but
// use the exact Jacobian and iterate to machine precision: stop once the step is below 1e-10 |x|
// (the remaining error is then ~1e-20), or at the rounding-noise floor (the step stopped
// shrinking while below 1e-7 |x|). A solution is accepted only where the distortion's Jacobian is
// positive (not beyond a fold of the lens model).

// Radial models: distorted = undistorted * M::radial(k, r^2); solve rd = r * g(r^2) for r, from r0.
template <class M>
bool radial_undistort(const double* k, double xd, double yd, double r0, double* u, double* v) {
  const double rd = sqrt(xd * xd + yd * yd);
  if (rd == 0.0) {
    *u = xd;
    *v = yd;
    return true;
  }
  double r = r0, prev = std::numeric_limits<double>::infinity();
  for (int it = 0; it < kMaxIterations; ++it) {
    const Dual<1> R = Dual<1>::variable(r, 0);
    const Dual<1> h = R * M::radial(k, R * R);
    const double dh = h.v[0];
    double step = (h.a - rd) / dh;
    if (!std::isfinite(step)) return false;
    const double radius = std::max(0.1 * std::abs(r), 0.1);
    if (std::abs(step) > radius) step = std::copysign(radius, step);
    r -= step;
    const double s = std::abs(step);
    if (s <= 1e-10 * r || (s <= 1e-7 * r && s >= prev)) {
      if (!(dh > 0.0) || !(r > 0.0)) return false;
      const double scale = r / rd;
      *u = xd * scale;
      *v = yd * scale;
      return std::isfinite(scale);
    }
    prev = s;
  }
  return false;
}

// General 2D Newton on M::distort(k, x) = (xd, yd). The Jacobian comes from dual numbers, or from
// M::distort_jacobian where a model hand-codes it for speed (M::kAnalyticJacobian).
template <class M>
bool newton_undistort(const double* k, double xd, double yd, double* u, double* v) {
  double x = xd, y = yd, prev = std::numeric_limits<double>::infinity();
  for (int it = 0; it < kMaxIterations; ++it) {
    Dual<2> fx, fy;
    if constexpr (M::kAnalyticJacobian) {
      M::distort_jacobian(k, x, y, &fx.a, &fy.a, fx.v, fy.v);
    } else {
      const Dual<2> X = Dual<2>::variable(x, 0), Y = Dual<2>::variable(y, 1);
      if (!M::distort(k, X, Y, &fx, &fy)) return false;
    }
    const double r0 = fx.a - xd, r1 = fy.a - yd;
    const double det = fx.v[0] * fy.v[1] - fx.v[1] * fy.v[0];
    const double idet = 1.0 / det;
    double s0 = (fy.v[1] * r0 - fx.v[1] * r1) * idet;
    double s1 = (fx.v[0] * r1 - fy.v[0] * r0) * idet;
    if (!std::isfinite(s0) || !std::isfinite(s1)) return false;
    double n2 = s0 * s0 + s1 * s1;
    const double radius2 = std::max(0.01 * (x * x + y * y), 0.01);
    if (n2 > radius2) {
      const double scale = sqrt(radius2 / n2);
      s0 *= scale;
      s1 *= scale;
      n2 = radius2;
    }
    x -= s0;
    y -= s1;
    const double x2 = x * x + y * y;
    if (n2 <= 1e-20 * x2 || (n2 <= 1e-14 * x2 && n2 >= prev)) {
      if (!(det > 0.0)) return false;
      *u = x;
      *v = y;
      return true;
    }
    prev = n2;
  }
  return false;
}

// ---------------------------------------------------------------------------------------------
// Distortion families.

struct NoDistortion {
  template <class T, class P>
  RADSFM_INLINE static bool distort(const P*, const T& u, const T& v, T* x, T* y) {
    *x = u;
    *y = v;
    return true;
  }
  static bool undistort(const double*, double x, double y, double* u, double* v) {
    *u = x;
    *v = y;
    return true;
  }
};

// distorted = undistorted * M::radial(k, r^2), undistortion by 1D Newton on the radius.
template <class M>
struct Radial {
  template <class T, class P>
  RADSFM_INLINE static bool distort(const P* k, const T& u, const T& v, T* x, T* y) {
    const T g = M::radial(k, u * u + v * v);
    *x = u * g;
    *y = v * g;
    return true;
  }
  static bool undistort(const double* k, double x, double y, double* u, double* v) {
    return radial_undistort<M>(k, x, y, sqrt(x * x + y * y), u, v);
  }
};

// Undistortion by 2D Newton on M::distort.
template <class M>
struct Newton {
  static constexpr bool kAnalyticJacobian = false;
  static bool undistort(const double* k, double x, double y, double* u, double* v) {
    return newton_undistort<M>(k, x, y, u, v);
  }
};

#define RADSFM_MODEL(ID, NAME, NUM_PARAMS, NUM_FOCAL, FISHEYE) \
  static constexpr CameraModelId kId = CameraModelId::ID;      \
  static constexpr const char* kName = NAME;                   \
  static constexpr int kNumParams = NUM_PARAMS;                \
  static constexpr int kNumFocal = NUM_FOCAL;                  \
  static constexpr bool kFisheye = FISHEYE;

// ---------------------------------------------------------------------------------------------
// The models (parameter order as COLMAP's).

// f, cx, cy
struct SimplePinhole : NoDistortion {
  RADSFM_MODEL(kSimplePinhole, "SIMPLE_PINHOLE", 3, 1, false)
};

// fx, fy, cx, cy
struct Pinhole : NoDistortion {
  RADSFM_MODEL(kPinhole, "PINHOLE", 4, 2, false)
};

// f, cx, cy, k
struct SimpleRadial : Radial<SimpleRadial> {
  RADSFM_MODEL(kSimpleRadial, "SIMPLE_RADIAL", 4, 1, false)
  template <class T, class P>
  RADSFM_INLINE static T radial(const P* k, const T& r2) {
    return 1.0 + k[0] * r2;
  }
};

// f, cx, cy, k1, k2
struct RadialModel : Radial<RadialModel> {
  RADSFM_MODEL(kRadial, "RADIAL", 5, 1, false)
  template <class T, class P>
  RADSFM_INLINE static T radial(const P* k, const T& r2) {
    return 1.0 + (k[0] + k[1] * r2) * r2;
  }
};

// fx, fy, cx, cy, k1, k2, p1, p2
struct OpenCV : Newton<OpenCV> {
  RADSFM_MODEL(kOpenCV, "OPENCV", 8, 2, false)
  template <class T, class P>
  RADSFM_INLINE static bool distort(const P* k, const T& u, const T& v, T* x, T* y) {
    const T u2 = u * u, v2 = v * v, uv = u * v, r2 = u2 + v2;
    const T g = 1.0 + (k[0] + k[1] * r2) * r2;
    *x = u * g + 2.0 * k[2] * uv + k[3] * (r2 + 2.0 * u2);
    *y = v * g + 2.0 * k[3] * uv + k[2] * (r2 + 2.0 * v2);
    return true;
  }
  // Value and Jacobian rows dx = (dx/du, dx/dv), dy = (dy/du, dy/dv), hand-coded (the Newton loop
  // of the most used model; ~1.4x faster than through Dual<2>). dx/dv == dy/du.
  static constexpr bool kAnalyticJacobian = true;
  static void distort_jacobian(const double* k, double u, double v, double* x, double* y,
                               double* dx, double* dy) {
    const double u2 = u * u, v2 = v * v, uv = u * v, r2 = u2 + v2;
    const double a = k[0] + k[1] * r2;  // g = 1 + a r2
    const double b = a + k[1] * r2;     // dg/d(r2) = b
    const double g = 1.0 + a * r2;
    *x = u * g + 2.0 * k[2] * uv + k[3] * (r2 + 2.0 * u2);
    *y = v * g + 2.0 * k[3] * uv + k[2] * (r2 + 2.0 * v2);
    const double off = 2.0 * (b * uv + k[2] * u + k[3] * v);
    dx[0] = g + 2.0 * (b * u2 + k[2] * v) + 6.0 * k[3] * u;
    dx[1] = off;
    dy[0] = off;
    dy[1] = g + 2.0 * (b * v2 + k[3] * u) + 6.0 * k[2] * v;
  }
};

// fx, fy, cx, cy, k1, k2, k3, k4   (fisheye coordinates theta = atan(r))
struct OpenCVFisheye : Radial<OpenCVFisheye> {
  RADSFM_MODEL(kOpenCVFisheye, "OPENCV_FISHEYE", 8, 2, true)
  template <class T, class P>
  RADSFM_INLINE static T radial(const P* k, const T& t2) {
    return 1.0 + (k[0] + (k[1] + (k[2] + k[3] * t2) * t2) * t2) * t2;
  }
};

// fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6
struct FullOpenCV : Newton<FullOpenCV> {
  RADSFM_MODEL(kFullOpenCV, "FULL_OPENCV", 12, 2, false)
  template <class T, class P>
  RADSFM_INLINE static bool distort(const P* k, const T& u, const T& v, T* x, T* y) {
    const T u2 = u * u, v2 = v * v, uv = u * v, r2 = u2 + v2;
    const T g = (1.0 + (k[0] + (k[1] + k[4] * r2) * r2) * r2) /
                (1.0 + (k[5] + (k[6] + k[7] * r2) * r2) * r2);
    *x = u * g + 2.0 * k[2] * uv + k[3] * (r2 + 2.0 * u2);
    *y = v * g + 2.0 * k[3] * uv + k[2] * (r2 + 2.0 * v2);
    return true;
  }
};

// fx, fy, cx, cy, omega
// COLMAP's branches are kept exactly (the forward map defines the model): the Taylor expansions for
// omega^2 < 1e-4 or r^2 < 1e-4. Note that COLMAP's small-omega "distortion" expansion is the one of
// the undistortion (1 + omega^2 r^2 / 3 - omega^2 / 12), so COLMAP's closed-form CamFromImg is not
// the inverse of its ImgFromCam there; ours is (closed-form start, then Newton on the forward map).
struct FOV : Radial<FOV> {
  RADSFM_MODEL(kFOV, "FOV", 5, 2, false)
  static constexpr double kTaylorEps = 1e-4;
  template <class T, class P>
  RADSFM_INLINE static T radial(const P* k, const T& r2) {
    const P& w = k[0];
    const P w2 = w * w;
    if (w2 < kTaylorEps) return (w2 * r2) / 3.0 - w2 / 12.0 + 1.0;
    if (r2 < kTaylorEps) {
      const P t = tan(w / 2.0);
      return (-2.0 * t * (4.0 * r2 * t * t - 3.0)) / (3.0 * w);
    }
    const T r = sqrt(r2);
    return atan(r * 2.0 * tan(w / 2.0)) / (r * w);
  }
  static bool undistort(const double* k, double x, double y, double* u, double* v) {
    const double w = k[0], w2 = w * w, rd2 = x * x + y * y, rd = sqrt(rd2);
    double g;  // COLMAP's closed form, as the starting point
    if (w2 < kTaylorEps) {
      g = (w2 * rd2) / 3.0 - w2 / 12.0 + 1.0;
    } else if (rd2 < kTaylorEps) {
      g = (w * (w * w * rd2 + 3.0)) / (6.0 * tan(w / 2.0));
    } else {
      if (!(rd * std::abs(w) < 0.5 * EIGEN_PI)) return false;  // beyond the model's field of view
      g = tan(rd * w) / (rd * 2.0 * tan(w / 2.0));
    }
    if (!(g > 0.0) || !std::isfinite(g)) return false;
    return radial_undistort<FOV>(k, x, y, rd * g, u, v);
  }
};

// f, cx, cy, k   (fisheye)
struct SimpleRadialFisheye : Radial<SimpleRadialFisheye> {
  RADSFM_MODEL(kSimpleRadialFisheye, "SIMPLE_RADIAL_FISHEYE", 4, 1, true)
  template <class T, class P>
  RADSFM_INLINE static T radial(const P* k, const T& t2) {
    return 1.0 + k[0] * t2;
  }
};

// f, cx, cy, k1, k2   (fisheye)
struct RadialFisheye : Radial<RadialFisheye> {
  RADSFM_MODEL(kRadialFisheye, "RADIAL_FISHEYE", 5, 1, true)
  template <class T, class P>
  RADSFM_INLINE static T radial(const P* k, const T& t2) {
    return 1.0 + (k[0] + k[1] * t2) * t2;
  }
};

// fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, sx1, sy1   (fisheye)
struct ThinPrismFisheye : Newton<ThinPrismFisheye> {
  RADSFM_MODEL(kThinPrismFisheye, "THIN_PRISM_FISHEYE", 12, 2, true)
  template <class T, class P>
  RADSFM_INLINE static bool distort(const P* k, const T& u, const T& v, T* x, T* y) {
    const T u2 = u * u, v2 = v * v, uv = u * v, r2 = u2 + v2;
    const T g = 1.0 + (k[0] + (k[1] + (k[4] + k[5] * r2) * r2) * r2) * r2;
    *x = u * g + 2.0 * k[2] * uv + k[3] * (r2 + 2.0 * u2) + k[6] * r2;
    *y = v * g + 2.0 * k[3] * uv + k[2] * (r2 + 2.0 * v2) + k[7] * r2;
    return true;
  }
};

// fx, fy, cx, cy, k0, k1, k2, k3, k4, k5, p0, p1, s0, s1, s2, s3   (fisheye; Aria's Fisheye624)
struct RadTanThinPrismFisheye : Newton<RadTanThinPrismFisheye> {
  RADSFM_MODEL(kRadTanThinPrismFisheye, "RAD_TAN_THIN_PRISM_FISHEYE", 16, 2, true)
  template <class T, class P>
  RADSFM_INLINE static bool distort(const P* k, const T& u, const T& v, T* x, T* y) {
    const T t2 = u * u + v * v;
    const T g =
        1.0 + (k[0] + (k[1] + (k[2] + (k[3] + (k[4] + k[5] * t2) * t2) * t2) * t2) * t2) * t2;
    const T a = u * g, b = v * g;
    const T a2 = a * a, b2 = b * b, ab = a * b, r2 = a2 + b2, r4 = r2 * r2;
    *x = a + 2.0 * k[7] * ab + k[6] * (r2 + 2.0 * a2) + k[8] * r2 + k[9] * r4;
    *y = b + 2.0 * k[6] * ab + k[7] * (r2 + 2.0 * b2) + k[10] * r2 + k[11] * r4;
    return true;
  }
};

// Fitzgibbon's one-parameter division model: the pixel ray is (xd, yd, 1 + k |xd|^2). Projection
// solves k rho^2 s^2 - s + 1 = 0 for the scale s = |xd| / rho and takes COLMAP's root
// s = 2 / (1 + sqrt(1 - 4 k rho^2)) (the one continuous at k = 0); unprojection is closed form and
// fails where COLMAP's would give a point that does not project back to the pixel.
struct Division {
  template <class T, class P>
  RADSFM_INLINE static bool distort(const P* k, const T& u, const T& v, T* x, T* y) {
    const T disc = 1.0 - 4.0 * k[0] * (u * u + v * v);
    if (disc < 0.0) return false;
    const T s = 2.0 / (1.0 + sqrt(disc));
    *x = u * s;
    *y = v * s;
    return true;
  }
  // Directly from a point (x, y, z), z > 0, as COLMAP: one square root and one division.
  static bool distort_point(const double* k, double x, double y, double z, double* a, double* b) {
    const double disc = z * z - 4.0 * k[0] * (x * x + y * y);
    if (disc < 0.0) return false;
    const double s = 2.0 / (z + sqrt(disc));
    *a = x * s;
    *b = y * s;
    return true;
  }
  static bool undistort(const double* k, double x, double y, double* u, double* v) {
    const double kr2 = k[0] * (x * x + y * y);
    // k > 0: the projection only reaches k rd^2 <= 1; k < 0: the ray must point forward.
    if (kr2 > 1.0 || !(1.0 + kr2 > 0.0)) return false;
    *u = x / (1.0 + kr2);
    *v = y / (1.0 + kr2);
    return true;
  }
};

// f, cx, cy, k
struct SimpleDivision : Division {
  RADSFM_MODEL(kSimpleDivision, "SIMPLE_DIVISION", 4, 1, false)
};

// fx, fy, cx, cy, k
struct DivisionModel : Division {
  RADSFM_MODEL(kDivision, "DIVISION", 5, 2, false)
};

// f, cx, cy   (equidistant fisheye)
struct SimpleFisheye : NoDistortion {
  RADSFM_MODEL(kSimpleFisheye, "SIMPLE_FISHEYE", 3, 1, true)
};

// fx, fy, cx, cy   (equidistant fisheye)
struct Fisheye : NoDistortion {
  RADSFM_MODEL(kFisheye, "FISHEYE", 4, 2, true)
};

#undef RADSFM_MODEL

// The one runtime dispatch: calls f(M{}) for the model, returns false for unsupported ids.
template <class F>
bool visit_model(CameraModelId id, F&& f) {
  switch (id) {
#define RADSFM_CASE(M) \
  case M::kId:         \
    return f(M{});
    RADSFM_CASE(SimplePinhole)
    RADSFM_CASE(Pinhole)
    RADSFM_CASE(SimpleRadial)
    RADSFM_CASE(RadialModel)
    RADSFM_CASE(OpenCV)
    RADSFM_CASE(OpenCVFisheye)
    RADSFM_CASE(FullOpenCV)
    RADSFM_CASE(FOV)
    RADSFM_CASE(SimpleRadialFisheye)
    RADSFM_CASE(RadialFisheye)
    RADSFM_CASE(ThinPrismFisheye)
    RADSFM_CASE(RadTanThinPrismFisheye)
    RADSFM_CASE(SimpleDivision)
    RADSFM_CASE(DivisionModel)
    RADSFM_CASE(SimpleFisheye)
    RADSFM_CASE(Fisheye)
#undef RADSFM_CASE
    default:
      return false;
  }
}

// ---------------------------------------------------------------------------------------------
// Model-independent parts: fisheye mapping, focal length and principal point.

// COLMAP's FisheyeFromNormal: uv -> uv * theta / r, theta = atan(r).
template <class T>
RADSFM_INLINE void fisheye_from_normal(const T& u, const T& v, T* a, T* b) {
  const T r2 = u * u + v * v;
  if (r2 > kEps * kEps) {
    const T r = sqrt(r2);
    const T s = atan(r) / r;
    *a = u * s;
    *b = v * s;
  } else {
    *a = u;
    *b = v;
  }
}

// COLMAP's NormalFromFisheye, except that angles theta >= pi/2 (not representable as uv; COLMAP
// returns them unscaled) fail.
bool normal_from_fisheye(double a, double b, double* u, double* v) {
  const double theta = sqrt(a * a + b * b);
  const double tc = theta * std::cos(theta);
  if (tc > kEps) {
    const double s = std::sin(theta) / tc;
    *u = a * s;
    *v = b * s;
  } else {
    if (theta > 1.0) return false;
    *u = a;
    *v = b;
  }
  return std::isfinite(*u) && std::isfinite(*v);
}

template <class M, class T, class P>
RADSFM_INLINE bool project(const P* p, const T& u, const T& v, T* x, T* y) {
  T a, b, xd, yd;
  if constexpr (M::kFisheye) {
    fisheye_from_normal(u, v, &a, &b);
  } else {
    a = u;
    b = v;
  }
  if (!M::distort(p + M::kNumFocal + 2, a, b, &xd, &yd)) return false;
  *x = p[0] * xd + p[M::kNumFocal];
  *y = p[M::kNumFocal - 1] * yd + p[M::kNumFocal + 1];
  return true;
}

// Models that project a 3D point directly (M::distort_point), instead of through uv = (x/z, y/z).
template <class M, class = void>
struct HasDistortPoint : std::false_type {};
template <class M>
struct HasDistortPoint<M, std::void_t<decltype(&M::distort_point)>> : std::true_type {};

template <class M>
RADSFM_INLINE bool project_point(const double* p, const double* q, double* x, double* y) {
  if (!(q[2] > kMinDepth)) return false;
  if constexpr (HasDistortPoint<M>::value) {
    double xd, yd;
    if (!M::distort_point(p + M::kNumFocal + 2, q[0], q[1], q[2], &xd, &yd)) return false;
    *x = p[0] * xd + p[M::kNumFocal];
    *y = p[M::kNumFocal - 1] * yd + p[M::kNumFocal + 1];
    return true;
  } else {
    const double iz = 1.0 / q[2];
    return project<M>(p, q[0] * iz, q[1] * iz, x, y);
  }
}

template <class M>
RADSFM_INLINE bool unproject(const double* p, double x, double y, double* u, double* v) {
  const double xd = (x - p[M::kNumFocal]) / p[0];
  const double yd = (y - p[M::kNumFocal + 1]) / p[M::kNumFocal - 1];
  if (!std::isfinite(xd) || !std::isfinite(yd)) return false;
  double a, b;
  if (!M::undistort(p + M::kNumFocal + 2, xd, yd, &a, &b)) return false;
  if constexpr (M::kFisheye) {
    return normal_from_fisheye(a, b, u, v);
  } else {
    *u = a;
    *v = b;
    return std::isfinite(a) && std::isfinite(b);
  }
}

// Pixel and d pixel / d uv.
template <class M>
bool project_with_jacobian(const double* p, double u, double v, Eigen::Vector2d* px,
                           Eigen::Matrix2d* J) {
  Dual<2> x, y;
  if (!project<M>(p, Dual<2>::variable(u, 0), Dual<2>::variable(v, 1), &x, &y)) return false;
  (*px) << x.a, y.a;
  (*J) << x.v[0], x.v[1], y.v[0], y.v[1];
  return px->allFinite() && J->allFinite();
}

// CameraProjector's functions (see models.h).
template <class M>
RADSFM_INLINE bool projector_value(const double* p, const double* q, double* px) {
  return project_point<M>(p, q, &px[0], &px[1]) && std::isfinite(px[0]) && std::isfinite(px[1]);
}

// Pixel and J = d pixel / d q (row-major 2 x 3) at the camera-frame point q.
template <class M>
RADSFM_INLINE bool projector_jacobian(const double* p, const double* q, double* px, double* J) {
  if (!(q[2] > kMinDepth)) return false;
  constexpr int nf = M::kNumFocal;
  const double fx = p[0], fy = p[nf - 1];
  if constexpr (HasDistortPoint<M>::value) {
    // Division model on the point: pixel = f (x, y) s + c with s = 2 / W, W = z + sqrt(D),
    // D = z^2 - 4 k (x^2 + y^2). ds/dq = -(s^2 / 2) dW/dq, dW/dq = (-4 k x, -4 k y, z) / sqrt(D)
    // + (0, 0, 1); at D = 0 the derivative is infinite (the projection's fold): rejected below.
    const double k = p[nf + 2], x = q[0], y = q[1], z = q[2];
    const double disc = z * z - 4.0 * k * (x * x + y * y);
    if (disc < 0.0) return false;
    const double sd = sqrt(disc), s = 2.0 / (z + sd), h = -0.5 * s * s / sd;
    const double ds[3] = {-4.0 * k * x * h, -4.0 * k * y * h, z * h - 0.5 * s * s};
    px[0] = fx * x * s + p[nf];
    px[1] = fy * y * s + p[nf + 1];
    for (int c = 0; c < 3; ++c) J[c] = fx * x * ds[c], J[3 + c] = fy * y * ds[c];
    J[0] += fx * s;
    J[4] += fy * s;
  } else {
    // pixel(uv(q)) with uv = (x / z, y / z): J = d pixel / d uv * [1 0 -u; 0 1 -v] / z.
    const double iz = 1.0 / q[2], u = q[0] * iz, v = q[1] * iz;
    double j00, j01, j10, j11;
    if constexpr (std::is_base_of_v<NoDistortion, M> && !M::kFisheye) {  // pinhole
      px[0] = fx * u + p[nf];
      px[1] = fy * v + p[nf + 1];
      j00 = fx, j01 = 0.0, j10 = 0.0, j11 = fy;
    } else {
      Dual<2> a, b;
      if (!project<M>(p, Dual<2>::variable(u, 0), Dual<2>::variable(v, 1), &a, &b)) return false;
      px[0] = a.a, px[1] = b.a;
      j00 = a.v[0], j01 = a.v[1], j10 = b.v[0], j11 = b.v[1];
    }
    J[0] = j00 * iz, J[1] = j01 * iz, J[2] = -(j00 * u + j01 * v) * iz;
    J[3] = j10 * iz, J[4] = j11 * iz, J[5] = -(j10 * u + j11 * v) * iz;
  }
  bool finite = std::isfinite(px[0]) && std::isfinite(px[1]);
  for (int c = 0; c < 6; ++c) finite &= std::isfinite(J[c]);
  return finite;
}

// p = R X + t, R column-major (Eigen's storage): p_r = sum_c R[r + 3 c] X_c + t_r.
RADSFM_INLINE void camera_point(const double* R, const double* t, const double* X, double* p) {
  for (int r = 0; r < 3; ++r) p[r] = R[r] * X[0] + R[r + 3] * X[1] + R[r + 6] * X[2] + t[r];
}

template <class M>
bool projector_world_value(const double* p, const double* R, const double* t, const double* X,
                           double* px) {
  double q[3];
  camera_point(R, t, X, q);
  return projector_value<M>(p, q, px);
}

// J_X = J_p R (2 x 3 row-major times 3 x 3 column-major).
template <class M>
bool projector_world_jacobian(const double* p, const double* R, const double* t, const double* X,
                              double* px, double* J) {
  double q[3], Jq[6];
  camera_point(R, t, X, q);
  if (!projector_jacobian<M>(p, q, px, Jq)) return false;
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < 3; ++c)
      J[3 * r + c] =
          Jq[3 * r] * R[3 * c] + Jq[3 * r + 1] * R[3 * c + 1] + Jq[3 * r + 2] * R[3 * c + 2];
  return true;
}

}  // namespace

// ---------------------------------------------------------------------------------------------

bool camera_model_supported(int model_id) {
  return visit_model(static_cast<CameraModelId>(model_id), [](auto) { return true; });
}

int num_camera_params(CameraModelId model_id) {
  int n = -1;
  visit_model(model_id, [&](auto m) {
    n = decltype(m)::kNumParams;
    return true;
  });
  return n;
}

std::string camera_model_name(CameraModelId model_id) {
  const char* name = "UNKNOWN";
  visit_model(model_id, [&](auto m) {
    name = decltype(m)::kName;
    return true;
  });
  return name;
}

Eigen::Vector2d focal_lengths(const Camera& cam) {
  Eigen::Vector2d f = Eigen::Vector2d::Zero();
  visit_model(cam.model_id, [&](auto m) {
    f << cam.params[0], cam.params[decltype(m)::kNumFocal - 1];
    return true;
  });
  return f;
}

Eigen::Vector2d principal_point(const Camera& cam) {
  Eigen::Vector2d c = Eigen::Vector2d::Zero();
  visit_model(cam.model_id, [&](auto m) {
    constexpr int nf = decltype(m)::kNumFocal;
    c << cam.params[nf], cam.params[nf + 1];
    return true;
  });
  return c;
}

bool img_from_cam_uv(const Camera& cam, const Eigen::Vector2d& uv, Eigen::Vector2d* px,
                     Eigen::Matrix2d* J) {
  const double* p = cam.params.data();
  return visit_model(cam.model_id, [&](auto m) {
    using M = decltype(m);
    if (J) return project_with_jacobian<M>(p, uv.x(), uv.y(), px, J);
    double x, y;
    if (!project<M>(p, uv.x(), uv.y(), &x, &y)) return false;
    (*px) << x, y;
    return std::isfinite(x) && std::isfinite(y);
  });
}

bool cam_from_img_uv(const Camera& cam, const Eigen::Vector2d& px, Eigen::Vector2d* uv,
                     Eigen::Matrix2d* J) {
  const double* p = cam.params.data();
  return visit_model(cam.model_id, [&](auto m) {
    using M = decltype(m);
    double u, v;
    if (!unproject<M>(p, px.x(), px.y(), &u, &v)) return false;
    (*uv) << u, v;
    if (J) {
      Eigen::Vector2d px2;
      Eigen::Matrix2d Jf;
      if (!project_with_jacobian<M>(p, u, v, &px2, &Jf)) return false;
      const double det = Jf.determinant();
      if (!(std::abs(det) > 0.0)) return false;
      *J = Jf.inverse();
    }
    return true;
  });
}

bool img_from_cam(const Camera& cam, const Eigen::Vector3d& p, Eigen::Vector2d* px,
                  Eigen::Matrix<double, 2, 3>* J) {
  if (!(p.z() > kMinDepth)) return false;
  if (!J) {
    return visit_model(cam.model_id, [&](auto m) {
      double x, y;
      if (!project_point<decltype(m)>(cam.params.data(), p.data(), &x, &y)) return false;
      (*px) << x, y;
      return std::isfinite(x) && std::isfinite(y);
    });
  }
  const double iz = 1.0 / p.z();
  const Eigen::Vector2d uv(p.x() * iz, p.y() * iz);
  Eigen::Matrix2d Juv;
  if (!img_from_cam_uv(cam, uv, px, &Juv)) return false;
  Eigen::Matrix<double, 2, 3> Jp;  // d uv / d p
  Jp << iz, 0.0, -uv.x() * iz, 0.0, iz, -uv.y() * iz;
  *J = Juv * Jp;
  return J->allFinite();
}

CameraProjector camera_projector(const Camera& cam) {
  CameraProjector pr;
  pr.params = cam.params.data();
  if (!visit_model(cam.model_id, [&](auto m) {
        using M = decltype(m);
        pr.project_fn = &projector_value<M>;
        pr.jacobian_fn = &projector_jacobian<M>;
        pr.world_fn = &projector_world_value<M>;
        pr.world_jacobian_fn = &projector_world_jacobian<M>;
        return true;
      }))
    throw std::invalid_argument("unsupported camera model id " +
                                std::to_string(static_cast<int>(cam.model_id)));
  return pr;
}

bool img_from_cam_uv_params_jacobian(const Camera& cam, const Eigen::Vector2d& uv,
                                     Eigen::Vector2d* px, double* J_params) {
  return visit_model(cam.model_id, [&](auto m) {
    using M = decltype(m);
    constexpr int np = M::kNumParams;
    using D = Dual<np>;
    D p[np];
    for (int i = 0; i < np; ++i) p[i] = D::variable(cam.params[i], i);
    D x, y;
    if (!project<M>(p, D(uv.x()), D(uv.y()), &x, &y)) return false;
    (*px) << x.a, y.a;
    for (int i = 0; i < np; ++i) {
      J_params[i] = x.v[i];
      J_params[np + i] = y.v[i];
    }
    return isfinite(x) && isfinite(y);
  });
}

// ---------------------------------------------------------------------------------------------
// Batched value-only versions: one dispatch, then a tight loop over the points.

void img_from_cam_batch(const Camera& cam, const double* points, std::size_t n, double* pixels,
                        bool* valid) {
  const double* p = cam.params.data();
  const bool supported = visit_model(cam.model_id, [&](auto m) {
    using M = decltype(m);
    for (std::size_t i = 0; i < n; ++i) {
      double x = NAN, y = NAN;
      const bool ok =
          project_point<M>(p, points + 3 * i, &x, &y) && std::isfinite(x) && std::isfinite(y);
      pixels[2 * i] = ok ? x : NAN;
      pixels[2 * i + 1] = ok ? y : NAN;
      if (valid) valid[i] = ok;
    }
    return true;
  });
  if (!supported)
    for (std::size_t i = 0; i < n; ++i) {
      pixels[2 * i] = pixels[2 * i + 1] = NAN;
      if (valid) valid[i] = false;
    }
}

void img_from_cam_uv_batch(const Camera& cam, const double* uv, std::size_t n, double* pixels,
                           bool* valid) {
  const double* p = cam.params.data();
  const bool supported = visit_model(cam.model_id, [&](auto m) {
    using M = decltype(m);
    for (std::size_t i = 0; i < n; ++i) {
      double x = NAN, y = NAN;
      const bool ok =
          project<M>(p, uv[2 * i], uv[2 * i + 1], &x, &y) && std::isfinite(x) && std::isfinite(y);
      pixels[2 * i] = ok ? x : NAN;
      pixels[2 * i + 1] = ok ? y : NAN;
      if (valid) valid[i] = ok;
    }
    return true;
  });
  if (!supported)
    for (std::size_t i = 0; i < n; ++i) {
      pixels[2 * i] = pixels[2 * i + 1] = NAN;
      if (valid) valid[i] = false;
    }
}

void cam_from_img_uv_batch(const Camera& cam, const double* pixels, std::size_t n, double* uv,
                           bool* valid) {
  const double* p = cam.params.data();
  const bool supported = visit_model(cam.model_id, [&](auto m) {
    using M = decltype(m);
    for (std::size_t i = 0; i < n; ++i) {
      double u = NAN, v = NAN;
      const bool ok = unproject<M>(p, pixels[2 * i], pixels[2 * i + 1], &u, &v);
      uv[2 * i] = ok ? u : NAN;
      uv[2 * i + 1] = ok ? v : NAN;
      if (valid) valid[i] = ok;
    }
    return true;
  });
  if (!supported)
    for (std::size_t i = 0; i < n; ++i) {
      uv[2 * i] = uv[2 * i + 1] = NAN;
      if (valid) valid[i] = false;
    }
}

}  // namespace radsfm
