#include "solvers/upgrade_d20.h"

#include "solvers/radial_upgrade_impl.h"

namespace radsfm::radial {

int upgrade_d20(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                std::vector<RadialCamera>* out, const UpgradeOptions& opt) {
  using S = fixed::Upgrade<RadialModel::kDistortion, 2, 0>;
  return opt.use_pep ? S::solve_pep(x, X, pose, out, opt) : S::solve(x, X, pose, out, opt);
}

}  // namespace radsfm::radial
