#include "triangulation/views.h"

#include <limits>

namespace radsfm {

Eigen::Matrix3d ViewSet::essential(int i, int j) const {
  // x_j = R x_i + tr maps camera i to camera j; E_ji = [tr]_x R satisfies uvh_j^T E_ji uvh_i = 0,
  // so E12 (i on the left) is its transpose.
  const Eigen::Matrix3d Rr = R[j] * R[i].transpose();
  const Eigen::Vector3d tr = t[j] - Rr * t[i];
  Eigen::Matrix3d tx;
  tx << 0, -tr(2), tr(1), tr(2), 0, -tr(0), -tr(1), tr(0), 0;
  return (tx * Rr).transpose();
}

double ViewSet::reprojection_error(int image, const Eigen::Vector3d& X,
                                   const Eigen::Vector2d& xy) const {
  Eigen::Vector2d px;
  if (!img_from_cam(camera(image), R[image] * X + t[image], &px))
    return std::numeric_limits<double>::infinity();
  const double e = (px - xy).norm();
  return std::isfinite(e) ? e : std::numeric_limits<double>::infinity();
}

std::vector<ViewKernel> ViewSet::kernels() const {
  std::vector<ViewKernel> k(num_images());
  for (int i = 0; i < num_images(); ++i)
    k[i] = ViewKernel{R[i], t[i], center(i), camera_projector(camera(i))};
  return k;
}

}  // namespace radsfm
