#include "solvers/upgrade_u03.h"

namespace radsfm::radial {

int upgrade_u03(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                std::vector<RadialCamera>* out, const UpgradeOptions& opt) {
  return upgrade_rational(RadialModel::kUndistortion, 0, 3, x, X, pose, out, opt);
}

}  // namespace radsfm::radial
