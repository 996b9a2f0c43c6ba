#include "solvers/upgrade_d33.h"

#include "solvers/radial_upgrade_impl.h"

namespace radsfm::radial {

int upgrade_d33(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                std::vector<RadialCamera>* out, const UpgradeOptions& opt) {
  // Non-minimal samples (LO) through the runtime-sized code: its thin-SVD compression is what
  // the localisation tests of this poorly conditioned model were validated with.
  if (std::min(x.size(), X.size()) > static_cast<size_t>(kUpgradeD33Minimal))
    return upgrade_rational_pep(RadialModel::kDistortion, 3, 3, x, X, pose, out, opt);
  return fixed::Upgrade<RadialModel::kDistortion, 3, 3>::solve_pep(x, X, pose, out, opt);
}

}  // namespace radsfm::radial
