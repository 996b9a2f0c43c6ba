// The catalogue of the named rational radial models (paper 001, Table 1) with a minimal upgrade
// solver: one row per model, in the one order used everywhere -- model-name parsing, the
// fixed-size dispatch of robust/estimators/absolute_pose_radial.cc, messages, the named upgrade
// solvers of the bindings and _core.rational_models(). A model added here is known to all of them.
#pragma once

#include <string>
#include <vector>

#include "solvers/radial_types.h"
#include "solvers/radial_upgrade.h"
#include "solvers/upgrade_d10.h"
#include "solvers/upgrade_d20.h"
#include "solvers/upgrade_d30.h"
#include "solvers/upgrade_d33.h"
#include "solvers/upgrade_u01.h"
#include "solvers/upgrade_u02.h"
#include "solvers/upgrade_u03.h"
#include "solvers/upgrade_u10.h"

namespace radsfm::radial {

// The signature shared by the catalogue's upgrade solvers.
using UpgradeSolverFn = int (*)(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                                std::vector<RadialCamera>* out, const UpgradeOptions& opt);

// upgrade_u01 with the common signature (it is linear: only opt.damping applies).
int upgrade_u01_solver(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                       std::vector<RadialCamera>* out, const UpgradeOptions& opt);

struct RationalModelInfo {
  const char* code;  // "D20": kind letter, np digit, nd digit
  const char* name;  // the paper's notation, "D(2,0)"
  RadialModel kind;
  int np;  // numerator coefficients mu
  int nd;  // denominator coefficients lambda
  UpgradeSolverFn solve;
  // Localisation: the LO non-minimal fits stay on the damped and polished path in every LO round
  // (no model of the catalogue needs it now: D(3,3), which had it, is as accurate without).
  bool careful_refinement = false;

  constexpr int minimal_sample() const { return 2 + np + nd; }  // of the upgrade solver
  constexpr char kind_letter() const { return kind == RadialModel::kDistortion ? 'D' : 'U'; }
};

inline constexpr RationalModelInfo kRationalModels[] = {
    {"D10", "D(1,0)", RadialModel::kDistortion, 1, 0, &upgrade_d10},
    {"D20", "D(2,0)", RadialModel::kDistortion, 2, 0, &upgrade_d20},
    {"D30", "D(3,0)", RadialModel::kDistortion, 3, 0, &upgrade_d30},
    {"D33", "D(3,3)", RadialModel::kDistortion, 3, 3, &upgrade_d33},
    {"U01", "U(0,1)", RadialModel::kUndistortion, 0, 1, &upgrade_u01_solver},
    {"U10", "U(1,0)", RadialModel::kUndistortion, 1, 0, &upgrade_u10},
    {"U02", "U(0,2)", RadialModel::kUndistortion, 0, 2, &upgrade_u02},
    {"U03", "U(0,3)", RadialModel::kUndistortion, 0, 3, &upgrade_u03},
};
inline constexpr int kNumRationalModels =
    static_cast<int>(sizeof(kRationalModels) / sizeof(kRationalModels[0]));

// The code is the kind letter and the two counts.
constexpr bool code_matches_counts(const RationalModelInfo& m) {
  return m.code[0] == m.kind_letter() && m.code[1] == '0' + m.np && m.code[2] == '0' + m.nd &&
         m.code[3] == '\0' && m.np <= 9 && m.nd <= 9;
}
constexpr bool catalogue_is_consistent() {
  for (const auto& m : kRationalModels)
    if (!code_matches_counts(m)) return false;
  return true;
}
static_assert(catalogue_is_consistent(), "kRationalModels: code must be <D|U><np><nd>");

// Index in kRationalModels of a code (case-insensitive, "d20" or "D20"), -1 if unknown.
int find_rational_model(const std::string& code);
// Index of the model of this kind and size, -1 if it is not in the catalogue.
int find_rational_model(RadialModel kind, int np, int nd);
// The codes in catalogue order, joined by sep ("D10, D20, ..., U03").
std::string rational_model_codes(const std::string& sep = ", ");

// The upgrade solver of a name: a catalogue code (case-insensitive), optionally with the suffix
// "_pep" (the polynomial eigenvalue route: sets opt->use_pep). Throws std::invalid_argument for
// an unknown name.
UpgradeSolverFn resolve_upgrade_solver(const std::string& name, UpgradeOptions* opt);

// Runs the upgrade solver of a name (resolve_upgrade_solver).
int run_upgrade_solver(const std::string& name, const Points2D& x, const Points3D& X,
                       const RadialPose1D& pose, const UpgradeOptions& opt,
                       std::vector<RadialCamera>* out);

}  // namespace radsfm::radial
