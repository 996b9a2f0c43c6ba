// The named upgrade solvers of radial_upgrade (_core) and bench_radial_solver (_testing).
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

#include "solvers/radial_upgrade.h"
#include "solvers/upgrade_d10.h"
#include "solvers/upgrade_d20.h"
#include "solvers/upgrade_d30.h"
#include "solvers/upgrade_d33.h"
#include "solvers/upgrade_u01.h"
#include "solvers/upgrade_u02.h"
#include "solvers/upgrade_u03.h"
#include "solvers/upgrade_u10.h"

namespace radsfm::bindings {

inline int run_upgrade(const std::string& name, const radial::Points2D& x, const radial::Points3D& X,
                const radial::RadialPose1D& pose, const radial::UpgradeOptions& opt,
                std::vector<radial::RadialCamera>* out) {
  if (name == "u01") return radial::upgrade_u01(x, X, pose, out, opt.damping);
  if (name == "u10") return radial::upgrade_u10(x, X, pose, out, opt);
  if (name == "d10") return radial::upgrade_d10(x, X, pose, out, opt);
  if (name == "d20") return radial::upgrade_d20(x, X, pose, out, opt);
  if (name == "d30") return radial::upgrade_d30(x, X, pose, out, opt);
  if (name == "d30_pep") {
    radial::UpgradeOptions o = opt;
    o.use_pep = true;
    return radial::upgrade_d30(x, X, pose, out, o);
  }
  if (name == "d33") return radial::upgrade_d33(x, X, pose, out, opt);
  if (name == "u02") return radial::upgrade_u02(x, X, pose, out, opt);
  if (name == "u03") return radial::upgrade_u03(x, X, pose, out, opt);
  throw std::invalid_argument("unknown upgrade solver " + name);
}

}  // namespace radsfm::bindings
