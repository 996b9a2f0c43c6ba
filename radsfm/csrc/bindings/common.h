// Shared helpers of the binding files of _core and _testing: numpy <-> C++ arrays, points,
// poses and cameras read from numpy.
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <Eigen/Core>
#include <stdexcept>
#include <string>
#include <vector>

#include "camera/models.h"
#include "solvers/radial_types.h"

namespace radsfm::bindings {

namespace nb = nanobind;

template <typename T>
using CArray = nb::ndarray<const T, nb::c_contig, nb::device::cpu>;

template <typename T>
using NpArray = nb::ndarray<nb::numpy, T>;

// Hands a vector to numpy without copying (numpy owns it through a capsule).
template <typename T>
NpArray<T> to_numpy(std::vector<T>&& v, std::vector<size_t> shape) {
  size_t total = 1;
  for (size_t s : shape) total *= s;
  if (total != v.size()) throw std::logic_error("to_numpy: shape does not match the data");
  auto* heap = new std::vector<T>(std::move(v));
  nb::capsule owner(heap, [](void* p) noexcept { delete static_cast<std::vector<T>*>(p); });
  return NpArray<T>(heap->data(), shape.size(), shape.data(), owner);
}

// Checks an input array's shape: dims of -1 match anything.
template <typename A>
void check_shape(const A& a, std::initializer_list<long> dims, const char* name) {
  bool ok = a.ndim() == dims.size();
  size_t i = 0;
  for (long d : dims) {
    if (!ok) break;
    ok = d < 0 || static_cast<long>(a.shape(i)) == d;
    ++i;
  }
  if (!ok) {
    std::string want = "(";
    for (long d : dims) want += (d < 0 ? std::string("N") : std::to_string(d)) + ",";
    want.back() = ')';
    throw std::invalid_argument(std::string(name) + " must have shape " + want);
  }
}

// A numpy bool array from a char mask.
inline NpArray<bool> bool_array(const std::vector<char>& v) {
  const size_t n = v.size();
  bool* p = new bool[n > 0 ? n : 1];
  for (size_t i = 0; i < n; ++i) p[i] = v[i] != 0;
  nb::capsule owner(p, [](void* q) noexcept { delete[] static_cast<bool*>(q); });
  size_t shape[1] = {n};
  return NpArray<bool>(p, 1, shape, owner);
}

// (N, 2) and (N, 3) arrays as point vectors.
inline std::vector<Eigen::Vector2d> read_points2(const CArray<double>& a, const char* name) {
  check_shape(a, {-1, 2}, name);
  std::vector<Eigen::Vector2d> p(a.shape(0));
  for (size_t i = 0; i < p.size(); ++i) p[i] << a.data()[2 * i], a.data()[2 * i + 1];
  return p;
}

inline std::vector<Eigen::Vector3d> read_points3(const CArray<double>& a, const char* name) {
  check_shape(a, {-1, 3}, name);
  std::vector<Eigen::Vector3d> p(a.shape(0));
  for (size_t i = 0; i < p.size(); ++i)
    p[i] << a.data()[3 * i], a.data()[3 * i + 1], a.data()[3 * i + 2];
  return p;
}

// A (3, 3) array, row-major.
inline Eigen::Matrix3d read_mat3(const CArray<double>& a, const char* name) {
  check_shape(a, {3, 3}, name);
  Eigen::Matrix3d M;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) M(r, c) = a.data()[3 * r + c];
  return M;
}

// 1D radial pose from R (3, 3) and t (2,) or (3,) (t3 ignored).
inline radial::RadialPose1D read_pose1d(const CArray<double>& R, const CArray<double>& t) {
  radial::RadialPose1D p;
  p.R = read_mat3(R, "R");
  if (t.ndim() != 1 || t.shape(0) < 2)
    throw std::invalid_argument("t must have shape (2,) or (3,)");
  p.t << t.data()[0], t.data()[1];
  return p;
}

// A COLMAP camera from its model id, size and parameter array (at least the model's count).
inline Camera make_colmap_camera(int model_id, int width, int height,
                                 const CArray<double>& params) {
  if (!camera_model_supported(model_id))
    throw std::invalid_argument("unsupported camera model id " + std::to_string(model_id));
  Camera c;
  c.model_id = static_cast<CameraModelId>(model_id);
  c.width = width;
  c.height = height;
  const int np = num_camera_params(c.model_id);
  if (params.ndim() != 1 || static_cast<int>(params.shape(0)) < np)
    throw std::invalid_argument("camera " + camera_model_name(c.model_id) + " needs " +
                                std::to_string(np) + " params");
  for (int i = 0; i < np; ++i) c.params[i] = params.data()[i];
  return c;
}

}  // namespace radsfm::bindings
