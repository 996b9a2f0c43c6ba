#include "solvers/upgrade_u02.h"

namespace radsfm::radial {

int upgrade_u02(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                std::vector<RadialCamera>* out, const UpgradeOptions& opt) {
  return upgrade_rational(RadialModel::kUndistortion, 0, 2, x, X, pose, out, opt);
}

}  // namespace radsfm::radial
