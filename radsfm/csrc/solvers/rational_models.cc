#include "solvers/rational_models.h"

#include <cctype>
#include <stdexcept>

namespace radsfm::radial {

int upgrade_u01_solver(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                       std::vector<RadialCamera>* out, const UpgradeOptions& opt) {
  return upgrade_u01(x, X, pose, out, opt.damping);
}

namespace {
std::string upper(const std::string& s) {
  std::string u = s;
  for (char& c : u) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return u;
}
}  // namespace

int find_rational_model(const std::string& code) {
  const std::string u = upper(code);
  for (int i = 0; i < kNumRationalModels; ++i)
    if (u == kRationalModels[i].code) return i;
  return -1;
}

int find_rational_model(RadialModel kind, int np, int nd) {
  for (int i = 0; i < kNumRationalModels; ++i) {
    const RationalModelInfo& m = kRationalModels[i];
    if (m.kind == kind && m.np == np && m.nd == nd) return i;
  }
  return -1;
}

std::string rational_model_codes(const std::string& sep) {
  std::string s;
  for (int i = 0; i < kNumRationalModels; ++i) {
    if (i) s += sep;
    s += kRationalModels[i].code;
  }
  return s;
}

UpgradeSolverFn resolve_upgrade_solver(const std::string& name, UpgradeOptions* opt) {
  std::string code = name;
  const std::string pep = "_pep";
  if (code.size() > pep.size() && code.compare(code.size() - pep.size(), pep.size(), pep) == 0) {
    code.resize(code.size() - pep.size());
    opt->use_pep = true;
  }
  const int id = find_rational_model(code);
  if (id < 0) throw std::invalid_argument("unknown upgrade solver " + name);
  return kRationalModels[id].solve;
}

int run_upgrade_solver(const std::string& name, const Points2D& x, const Points3D& X,
                       const RadialPose1D& pose, const UpgradeOptions& opt,
                       std::vector<RadialCamera>* out) {
  UpgradeOptions o = opt;
  const UpgradeSolverFn solve = resolve_upgrade_solver(name, &o);
  return solve(x, X, pose, out, o);
}

}  // namespace radsfm::radial
