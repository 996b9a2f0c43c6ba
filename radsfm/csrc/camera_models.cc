// STUB: to be replaced by the real implementation of camera_models.h.
#include "camera_models.h"
namespace radsfm {
bool camera_model_supported(int model_id) { return false; }
int num_camera_params(CameraModelId model_id) { return -1; }
std::string camera_model_name(CameraModelId model_id) { return "UNKNOWN"; }
Eigen::Vector2d focal_lengths(const Camera& cam) { return Eigen::Vector2d::Zero(); }
Eigen::Vector2d principal_point(const Camera& cam) { return Eigen::Vector2d::Zero(); }
bool img_from_cam_uv(const Camera&, const Eigen::Vector2d&, Eigen::Vector2d*, Eigen::Matrix2d*) { return false; }
bool cam_from_img_uv(const Camera&, const Eigen::Vector2d&, Eigen::Vector2d*, Eigen::Matrix2d*) { return false; }
bool img_from_cam(const Camera&, const Eigen::Vector3d&, Eigen::Vector2d*, Eigen::Matrix<double, 2, 3>*) { return false; }
bool img_from_cam_uv_params_jacobian(const Camera&, const Eigen::Vector2d&, Eigen::Vector2d*, double*) { return false; }
}  // namespace radsfm
