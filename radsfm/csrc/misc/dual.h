// A minimal forward-mode dual number (value + N partial derivatives) for exact Jacobians of small
// templated functions (camera models). Mixed arithmetic with plain doubles is supported so that
// constant inputs (e.g. camera parameters when differentiating w.r.t. a point) cost nothing extra.
// Elementary functions are found by argument-dependent lookup: write `using std::sqrt; sqrt(x)`.
#pragma once

#include <cmath>

// Force inlining of small numeric kernels (GCC otherwise keeps dual-number model code out of line).
#if defined(__GNUC__) || defined(__clang__)
#define RADSFM_INLINE inline __attribute__((always_inline))
#elif defined(_MSC_VER)
#define RADSFM_INLINE __forceinline
#else
#define RADSFM_INLINE inline
#endif

namespace radsfm {

template <int N>
struct Dual {
  double a = 0.0;    // value
  double v[N] = {};  // partial derivatives

  Dual() = default;
  Dual(double value) : a(value) {}  // NOLINT: implicit constant promotion is the point
  // The i-th independent variable with the given value.
  static Dual variable(double value, int i) {
    Dual d(value);
    d.v[i] = 1.0;
    return d;
  }

  Dual& operator+=(const Dual& o) {
    a += o.a;
    for (int i = 0; i < N; ++i) v[i] += o.v[i];
    return *this;
  }
  Dual& operator-=(const Dual& o) {
    a -= o.a;
    for (int i = 0; i < N; ++i) v[i] -= o.v[i];
    return *this;
  }
  Dual& operator*=(const Dual& o) { return *this = *this * o; }
  Dual& operator/=(const Dual& o) { return *this = *this / o; }
  Dual& operator+=(double s) {
    a += s;
    return *this;
  }
  Dual& operator-=(double s) {
    a -= s;
    return *this;
  }
  Dual& operator*=(double s) {
    a *= s;
    for (int i = 0; i < N; ++i) v[i] *= s;
    return *this;
  }
  Dual& operator/=(double s) { return *this *= (1.0 / s); }

  friend Dual operator-(const Dual& x) {
    Dual r;
    r.a = -x.a;
    for (int i = 0; i < N; ++i) r.v[i] = -x.v[i];
    return r;
  }
  friend Dual operator+(const Dual& x) { return x; }

  friend Dual operator+(Dual x, const Dual& y) { return x += y; }
  friend Dual operator-(Dual x, const Dual& y) { return x -= y; }
  friend Dual operator+(Dual x, double s) { return x += s; }
  friend Dual operator+(double s, Dual x) { return x += s; }
  friend Dual operator-(Dual x, double s) { return x -= s; }
  friend Dual operator-(double s, const Dual& x) {
    Dual r = -x;
    r.a += s;
    return r;
  }
  friend Dual operator*(const Dual& x, const Dual& y) {
    Dual r;
    r.a = x.a * y.a;
    for (int i = 0; i < N; ++i) r.v[i] = x.a * y.v[i] + y.a * x.v[i];
    return r;
  }
  friend Dual operator*(Dual x, double s) { return x *= s; }
  friend Dual operator*(double s, Dual x) { return x *= s; }
  friend Dual operator/(const Dual& x, const Dual& y) {
    const double inv = 1.0 / y.a;
    Dual r;
    r.a = x.a * inv;
    for (int i = 0; i < N; ++i) r.v[i] = (x.v[i] - r.a * y.v[i]) * inv;
    return r;
  }
  friend Dual operator/(Dual x, double s) { return x /= s; }
  friend Dual operator/(double s, const Dual& y) {
    const double inv = 1.0 / y.a;
    Dual r;
    r.a = s * inv;
    const double d = -r.a * inv;
    for (int i = 0; i < N; ++i) r.v[i] = d * y.v[i];
    return r;
  }

  // Comparisons look at the value only (branch selection, as ceres::Jet).
  friend bool operator<(const Dual& x, const Dual& y) { return x.a < y.a; }
  friend bool operator>(const Dual& x, const Dual& y) { return x.a > y.a; }
  friend bool operator<=(const Dual& x, const Dual& y) { return x.a <= y.a; }
  friend bool operator>=(const Dual& x, const Dual& y) { return x.a >= y.a; }
  friend bool operator<(const Dual& x, double s) { return x.a < s; }
  friend bool operator>(const Dual& x, double s) { return x.a > s; }
  friend bool operator<=(const Dual& x, double s) { return x.a <= s; }
  friend bool operator>=(const Dual& x, double s) { return x.a >= s; }
  friend bool operator<(double s, const Dual& x) { return s < x.a; }
  friend bool operator>(double s, const Dual& x) { return s > x.a; }

  // f(x) with f(x.a) = fa and f'(x.a) = dfa.
  static Dual chain(const Dual& x, double fa, double dfa) {
    Dual r;
    r.a = fa;
    for (int i = 0; i < N; ++i) r.v[i] = dfa * x.v[i];
    return r;
  }

  friend Dual sqrt(const Dual& x) {
    const double s = std::sqrt(x.a);
    return chain(x, s, 0.5 / s);
  }
  friend Dual atan(const Dual& x) { return chain(x, std::atan(x.a), 1.0 / (1.0 + x.a * x.a)); }
  friend Dual tan(const Dual& x) {
    const double t = std::tan(x.a);
    return chain(x, t, 1.0 + t * t);
  }
  friend Dual sin(const Dual& x) { return chain(x, std::sin(x.a), std::cos(x.a)); }
  friend Dual cos(const Dual& x) { return chain(x, std::cos(x.a), -std::sin(x.a)); }
  friend Dual abs(const Dual& x) { return x.a < 0 ? -x : x; }
  friend Dual atan2(const Dual& y, const Dual& x) {
    const double n = x.a * x.a + y.a * y.a;
    Dual r;
    r.a = std::atan2(y.a, x.a);
    for (int i = 0; i < N; ++i) r.v[i] = (x.a * y.v[i] - y.a * x.v[i]) / n;
    return r;
  }
  friend bool isfinite(const Dual& x) {
    if (!std::isfinite(x.a)) return false;
    for (int i = 0; i < N; ++i)
      if (!std::isfinite(x.v[i])) return false;
    return true;
  }
};

// Value of a double or a dual number.
inline double value_of(double x) { return x; }
template <int N>
inline double value_of(const Dual<N>& x) {
  return x.a;
}

}  // namespace radsfm
