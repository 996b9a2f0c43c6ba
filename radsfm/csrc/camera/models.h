// COLMAP camera models, matching COLMAP 4.x (src/colmap/sensor/models.h) exactly.
//
// Conventions (as COLMAP):
//   * a camera-frame point p = (x, y, z); its normalised coordinates uv = (x/z, y/z);
//   * image (pixel) coordinates with the centre of the top-left pixel at (0.5, 0.5);
//   * params in COLMAP's order for the model (e.g. OPENCV: fx, fy, cx, cy, k1, k2, p1, p2).
//
// Two levels:
//   img_from_cam_uv / cam_from_img_uv  work on normalised coordinates uv (perspective and
//                                       distortion); for the fisheye models uv is still
//                                       (x/z, y/z), as COLMAP.
//   img_from_cam                        projects a 3D camera-frame point, rejects z <= kMinDepth.
// Jacobians are exact (analytic or forward-mode automatic differentiation), never finite
// differences.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <string>

namespace radsfm {

// COLMAP's model ids (CameraModelId in COLMAP 4.2).
enum class CameraModelId : int {
  kInvalid = -1,
  kSimplePinhole = 0,
  kPinhole = 1,
  kSimpleRadial = 2,
  kRadial = 3,
  kOpenCV = 4,
  kOpenCVFisheye = 5,
  kFullOpenCV = 6,
  kFOV = 7,
  kSimpleRadialFisheye = 8,
  kRadialFisheye = 9,
  kThinPrismFisheye = 10,
  kRadTanThinPrismFisheye = 11,
  kSimpleDivision = 12,
  kDivision = 13,
  kSimpleFisheye = 14,
  kFisheye = 15,
};

constexpr int kMaxCameraParams = 16;
constexpr double kMinDepth = 1e-12;  // COLMAP's cheirality threshold (z > eps)

struct Camera {
  CameraModelId model_id = CameraModelId::kInvalid;
  int width = 0;
  int height = 0;
  std::array<double, kMaxCameraParams> params{};  // first num_camera_params(model_id) used
};

// True for every model implemented here (the list above); false for EUCM, EQUIRECTANGULAR, ...
bool camera_model_supported(int model_id);
// Number of parameters of a model (COLMAP's), -1 if unsupported.
int num_camera_params(CameraModelId model_id);
// COLMAP's model name ("OPENCV", ...), "UNKNOWN" if unsupported.
std::string camera_model_name(CameraModelId model_id);
// Focal lengths (fx, fy) and principal point (cx, cy) of a camera (fx == fy for single-focal
// models).
Eigen::Vector2d focal_lengths(const Camera& cam);
Eigen::Vector2d principal_point(const Camera& cam);

// Normalised coordinates -> pixel. J (optional) = d pixel / d uv.  Always succeeds for finite input
// (returns false only for non-finite results).
bool img_from_cam_uv(const Camera& cam, const Eigen::Vector2d& uv, Eigen::Vector2d* px,
                     Eigen::Matrix2d* J = nullptr);

// Pixel -> normalised coordinates uv (COLMAP's CamFromImg: closed form where there is one, else the
// same iterative undistortion as COLMAP, to convergence). J (optional) = d uv / d pixel, the
// inverse of the forward Jacobian at the solution. Returns false if the undistortion fails (no
// convergence, outside the model's domain, non-finite).
bool cam_from_img_uv(const Camera& cam, const Eigen::Vector2d& px, Eigen::Vector2d* uv,
                     Eigen::Matrix2d* J = nullptr);

// Camera-frame 3D point -> pixel; false if z <= kMinDepth. J (optional) = d pixel / d p.
bool img_from_cam(const Camera& cam, const Eigen::Vector3d& p, Eigen::Vector2d* px,
                  Eigen::Matrix<double, 2, 3>* J = nullptr);

// A camera's projection with the model resolved once (per view), for loops over many observations
// (scoring, point refinement): plain function pointers into the model's templated code, so each
// call pays neither the model switch nor the uv-level Jacobian's second dispatch, and the world
// versions fuse the pose (p = R X + t, J_X = J_p R) into the same call. Same semantics as
// img_from_cam: false if z <= kMinDepth, outside the model's domain or not finite. J is d pixel /
// d p (or d X), row-major 2 x 3, exact: hand-derived for the division and pinhole models,
// forward-mode dual numbers through the model's distortion for the others. `cam` must outlive the
// projector.
struct CameraProjector {
  using Rotation = Eigen::Matrix3d;  // cam_from_world rotation (column-major storage)
  const double* params = nullptr;
  bool (*project_fn)(const double* params, const double* p, double* px) = nullptr;
  bool (*jacobian_fn)(const double* params, const double* p, double* px, double* J) = nullptr;
  bool (*world_fn)(const double* params, const double* R, const double* t, const double* X,
                   double* px) = nullptr;
  bool (*world_jacobian_fn)(const double* params, const double* R, const double* t, const double* X,
                            double* px, double* J) = nullptr;
  bool project(const Eigen::Vector3d& p, Eigen::Vector2d* px) const {
    return project_fn(params, p.data(), px->data());
  }
  bool project(const Eigen::Vector3d& p, Eigen::Vector2d* px,
               Eigen::Matrix<double, 2, 3, Eigen::RowMajor>* J) const {
    return jacobian_fn(params, p.data(), px->data(), J->data());
  }
  // World point X seen from pose (R, t).
  bool project(const Rotation& R, const Eigen::Vector3d& t, const Eigen::Vector3d& X,
               Eigen::Vector2d* px) const {
    return world_fn(params, R.data(), t.data(), X.data(), px->data());
  }
  bool project(const Rotation& R, const Eigen::Vector3d& t, const Eigen::Vector3d& X,
               Eigen::Vector2d* px, Eigen::Matrix<double, 2, 3, Eigen::RowMajor>* J) const {
    return world_jacobian_fn(params, R.data(), t.data(), X.data(), px->data(), J->data());
  }
};
// Throws std::invalid_argument for an unsupported model.
CameraProjector camera_projector(const Camera& cam);

// d pixel / d params at normalised point uv (2 x num_camera_params, row-major into J_params, which
// must hold 2 * kMaxCameraParams doubles). For the localisation and bundle-adjustment code.
bool img_from_cam_uv_params_jacobian(const Camera& cam, const Eigen::Vector2d& uv,
                                     Eigen::Vector2d* px, double* J_params);

// (J_params layout: dense row-major 2 x P, i.e. J_params[r * P + c] with P = num_camera_params.)
//
// Where this differs from COLMAP 4.2.1 (everything else matches pycolmap to rounding):
//   * img_from_cam_uv also fails outside the division models' domain (1 - 4 k |uv|^2 < 0, where
//     COLMAP fails too); img_from_cam rejects z <= kMinDepth for every model (COLMAP: z < 2.2e-16,
//     and no check at all for the division models);
//   * cam_from_img_uv fails instead of returning COLMAP's meaningless values for fisheye angles
//     >= pi/2, division-model pixels whose ray points backwards (k < 0, 1 + k rd^2 <= 0) or that
//     no point projects to (k > 0, k rd^2 > 1), FOV pixels beyond the field of view
//     (rd |omega| >= pi/2), and undistortion roots beyond a fold (det of the distortion Jacobian
//     <= 0);
//   * FOV: cam_from_img_uv is the exact inverse of img_from_cam_uv also in COLMAP's Taylor branches
//     (COLMAP's small-omega expansions of projection and unprojection are not mutually inverse).

// Batched value-only versions for n points (row-major arrays: points n x 3, uv / pixels n x 2).
// The model is dispatched once per call. Rows that fail are set to NaN with valid[i] = false
// (valid may be null). Semantics per point are those of the single-point functions above.
void img_from_cam_batch(const Camera& cam, const double* points, std::size_t n, double* pixels,
                        bool* valid);
void img_from_cam_uv_batch(const Camera& cam, const double* uv, std::size_t n, double* pixels,
                           bool* valid);
void cam_from_img_uv_batch(const Camera& cam, const double* pixels, std::size_t n, double* uv,
                           bool* valid);

}  // namespace radsfm
