#include "solvers/upgrade_u03.h"

#include "solvers/radial_upgrade_impl.h"

namespace radsfm::radial {

int upgrade_u03(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                std::vector<RadialCamera>* out, const UpgradeOptions& opt) {
  using S = fixed::Upgrade<RadialModel::kUndistortion, 0, 3>;
  return opt.use_pep ? S::solve_pep(x, X, pose, out, opt) : S::solve(x, X, pose, out, opt);
}

}  // namespace radsfm::radial
