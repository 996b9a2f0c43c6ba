#include "solvers/upgrade_u10.h"

namespace radsfm::radial {

int upgrade_u10(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                std::vector<RadialCamera>* out, const UpgradeOptions& opt) {
  return upgrade_rational(RadialModel::kUndistortion, 1, 0, x, X, pose, out, opt);
}

}  // namespace radsfm::radial
