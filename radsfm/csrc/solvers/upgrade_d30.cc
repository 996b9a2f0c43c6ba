#include "solvers/upgrade_d30.h"

namespace radsfm::radial {

int upgrade_d30(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                std::vector<RadialCamera>* out, const UpgradeOptions& opt) {
  return upgrade_rational(RadialModel::kDistortion, 3, 0, x, X, pose, out, opt);
}

}  // namespace radsfm::radial
