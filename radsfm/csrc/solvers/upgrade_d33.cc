#include "solvers/upgrade_d33.h"

namespace radsfm::radial {

int upgrade_d33(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                std::vector<RadialCamera>* out, const UpgradeOptions& opt) {
  return upgrade_rational_pep(RadialModel::kDistortion, 3, 3, x, X, pose, out, opt);
}

}  // namespace radsfm::radial
