// Python bindings of the camera models (camera/models.h), vectorised over points.
// Inputs: float64 C-contiguous numpy arrays; outputs: new numpy arrays. Failed points get NaN
// values (pixels / uv / Jacobians) and valid = False. The GIL is released around the loops.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>

#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "camera/models.h"

namespace nb = nanobind;

namespace radsfm::bindings {
namespace {

using InArray = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;
template <class T>
using OutArray = nb::ndarray<nb::numpy, T>;

// A buffer that becomes a numpy array (ownership moves to the array's capsule).
template <class T>
struct Buffer {
  std::unique_ptr<T[]> data;
  std::vector<size_t> shape;
  explicit Buffer(std::vector<size_t> s) : shape(std::move(s)) {
    size_t n = 1;
    for (size_t d : shape) n *= d;
    data.reset(new T[n > 0 ? n : 1]);
  }
  T* get() { return data.get(); }
  OutArray<T> release() {
    T* p = data.release();
    nb::capsule owner(p, [](void* q) noexcept { delete[] static_cast<T*>(q); });
    return OutArray<T>(p, shape.size(), shape.data(), owner);
  }
};

Camera make_camera(int model_id, int width, int height, const InArray& params) {
  if (!camera_model_supported(model_id))
    throw nb::value_error(("unsupported camera model id " + std::to_string(model_id)).c_str());
  const auto id = static_cast<CameraModelId>(model_id);
  const int np = num_camera_params(id);
  if (params.ndim() != 1 || static_cast<int>(params.shape(0)) != np)
    throw nb::value_error((camera_model_name(id) + " takes " + std::to_string(np) +
                           " params, got an array of " +
                           (params.ndim() == 1 ? std::to_string(params.shape(0)) + " values"
                                               : std::to_string(params.ndim()) + " dimensions"))
                              .c_str());
  Camera cam;
  cam.model_id = id;
  cam.width = width;
  cam.height = height;
  for (int i = 0; i < np; ++i) cam.params[i] = params.data()[i];
  return cam;
}

size_t check_points(const InArray& a, size_t cols, const char* name) {
  if (a.ndim() != 2 || a.shape(1) != cols) {
    std::string shape = "(";
    for (size_t i = 0; i < a.ndim(); ++i) shape += (i ? ", " : "") + std::to_string(a.shape(i));
    shape += a.ndim() == 1 ? ",)" : ")";
    throw nb::value_error(
        (std::string(name) + " must have shape (N, " + std::to_string(cols) + "), got " + shape)
            .c_str());
  }
  return a.shape(0);
}

// Shared driver of the batched value-only functions.
template <class F>
std::tuple<OutArray<double>, OutArray<bool>> batch(int model_id, int width, int height,
                                                   const InArray& params, const InArray& in,
                                                   size_t cols, const char* name, F&& f) {
  const Camera cam = make_camera(model_id, width, height, params);
  const size_t n = check_points(in, cols, name);
  Buffer<double> out({n, 2});
  Buffer<bool> valid({n});
  {
    nb::gil_scoped_release release;
    f(cam, in.data(), n, out.get(), valid.get());
  }
  return {out.release(), valid.release()};
}

// Shared driver of the Jacobian functions: f(cam, in_row, out_row(2), J_row(rows x cols)) -> bool.
template <class F>
std::tuple<OutArray<double>, OutArray<double>, OutArray<bool>> with_jacobian(
    int model_id, int width, int height, const InArray& params, const InArray& in, size_t cols,
    const char* name, size_t jcols_or_zero, F&& f) {
  const Camera cam = make_camera(model_id, width, height, params);
  const size_t n = check_points(in, cols, name);
  const size_t jc = jcols_or_zero ? jcols_or_zero : num_camera_params(cam.model_id);
  Buffer<double> out({n, 2});
  Buffer<double> J({n, 2, jc});
  Buffer<bool> valid({n});
  {
    nb::gil_scoped_release release;
    const double* x = in.data();
    for (size_t i = 0; i < n; ++i) {
      double* Ji = J.get() + 2 * jc * i;
      const bool ok = f(cam, x + cols * i, out.get() + 2 * i, Ji);
      valid.get()[i] = ok;
      if (!ok) {
        out.get()[2 * i] = out.get()[2 * i + 1] = NAN;
        for (size_t j = 0; j < 2 * jc; ++j) Ji[j] = NAN;
      }
    }
  }
  return {out.release(), J.release(), valid.release()};
}

template <int R, int C>
void store(const Eigen::Matrix<double, R, C>& M, double* out) {
  for (int r = 0; r < R; ++r)
    for (int c = 0; c < C; ++c) out[r * C + c] = M(r, c);
}

}  // namespace

void register_cameras(nb::module_& m) {
  m.def("camera_model_supported", &camera_model_supported, nb::arg("model_id"),
        "True if the COLMAP camera model id is implemented.");
  m.def(
      "camera_num_params", [](int id) { return num_camera_params(static_cast<CameraModelId>(id)); },
      nb::arg("model_id"), "Number of parameters of a COLMAP camera model (-1 if unsupported).");
  m.def(
      "camera_model_name", [](int id) { return camera_model_name(static_cast<CameraModelId>(id)); },
      nb::arg("model_id"), "COLMAP name of a camera model id ('UNKNOWN' if unsupported).");

  m.def(
      "camera_img_from_cam",
      [](int id, int w, int h, const InArray& params, const InArray& points) {
        return batch(id, w, h, params, points, 3, "points", &img_from_cam_batch);
      },
      nb::arg("model_id"), nb::arg("width"), nb::arg("height"), nb::arg("params"),
      nb::arg("points"),
      "Camera-frame points (N,3) -> (pixels (N,2), valid (N,)); z <= 1e-12 is invalid.");
  m.def(
      "camera_img_from_cam_uv",
      [](int id, int w, int h, const InArray& params, const InArray& uv) {
        return batch(id, w, h, params, uv, 2, "uv", &img_from_cam_uv_batch);
      },
      nb::arg("model_id"), nb::arg("width"), nb::arg("height"), nb::arg("params"), nb::arg("uv"),
      "Normalised coordinates (N,2) -> (pixels (N,2), valid (N,)).");
  m.def(
      "camera_cam_from_img",
      [](int id, int w, int h, const InArray& params, const InArray& pixels) {
        return batch(id, w, h, params, pixels, 2, "pixels", &cam_from_img_uv_batch);
      },
      nb::arg("model_id"), nb::arg("width"), nb::arg("height"), nb::arg("params"),
      nb::arg("pixels"), "Pixels (N,2) -> (normalised uv (N,2), valid (N,)).");

  m.def(
      "camera_img_from_cam_jacobian",
      [](int id, int w, int h, const InArray& params, const InArray& points) {
        return with_jacobian(id, w, h, params, points, 3, "points", 3,
                             [](const Camera& cam, const double* p, double* px, double* J) {
                               Eigen::Vector2d x;
                               Eigen::Matrix<double, 2, 3> Jm;
                               if (!img_from_cam(cam, Eigen::Vector3d(p[0], p[1], p[2]), &x, &Jm))
                                 return false;
                               px[0] = x.x();
                               px[1] = x.y();
                               store(Jm, J);
                               return true;
                             });
      },
      nb::arg("model_id"), nb::arg("width"), nb::arg("height"), nb::arg("params"),
      nb::arg("points"), "Points (N,3) -> (pixels (N,2), d pixel / d point (N,2,3), valid (N,)).");
  m.def(
      "camera_img_from_cam_uv_jacobian",
      [](int id, int w, int h, const InArray& params, const InArray& uv) {
        return with_jacobian(id, w, h, params, uv, 2, "uv", 2,
                             [](const Camera& cam, const double* q, double* px, double* J) {
                               Eigen::Vector2d x;
                               Eigen::Matrix2d Jm;
                               if (!img_from_cam_uv(cam, Eigen::Vector2d(q[0], q[1]), &x, &Jm))
                                 return false;
                               px[0] = x.x();
                               px[1] = x.y();
                               store(Jm, J);
                               return true;
                             });
      },
      nb::arg("model_id"), nb::arg("width"), nb::arg("height"), nb::arg("params"), nb::arg("uv"),
      "uv (N,2) -> (pixels (N,2), d pixel / d uv (N,2,2), valid (N,)).");
  m.def(
      "camera_cam_from_img_jacobian",
      [](int id, int w, int h, const InArray& params, const InArray& pixels) {
        return with_jacobian(id, w, h, params, pixels, 2, "pixels", 2,
                             [](const Camera& cam, const double* q, double* uv, double* J) {
                               Eigen::Vector2d x;
                               Eigen::Matrix2d Jm;
                               if (!cam_from_img_uv(cam, Eigen::Vector2d(q[0], q[1]), &x, &Jm))
                                 return false;
                               uv[0] = x.x();
                               uv[1] = x.y();
                               store(Jm, J);
                               return true;
                             });
      },
      nb::arg("model_id"), nb::arg("width"), nb::arg("height"), nb::arg("params"),
      nb::arg("pixels"), "Pixels (N,2) -> (uv (N,2), d uv / d pixel (N,2,2), valid (N,)).");
  m.def(
      "camera_params_jacobian",
      [](int id, int w, int h, const InArray& params, const InArray& uv) {
        return with_jacobian(id, w, h, params, uv, 2, "uv", 0,
                             [](const Camera& cam, const double* q, double* px, double* J) {
                               Eigen::Vector2d x;
                               if (!img_from_cam_uv_params_jacobian(cam,
                                                                    Eigen::Vector2d(q[0], q[1]), &x,
                                                                    J))
                                 return false;
                               px[0] = x.x();
                               px[1] = x.y();
                               return true;
                             });
      },
      nb::arg("model_id"), nb::arg("width"), nb::arg("height"), nb::arg("params"), nb::arg("uv"),
      "uv (N,2) -> (pixels (N,2), d pixel / d params (N,2,P), valid (N,)).");
}

}  // namespace radsfm::bindings
