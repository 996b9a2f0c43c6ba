// The _core extension module: one register_* function per area, defined beside this file.
// (Test- and benchmark-only bindings: the separate module radsfm._testing, testing/module.cc.)
#include <nanobind/nanobind.h>

// The package version, [project] version of pyproject.toml (CMakeLists.txt passes it).
#ifndef RADSFM_VERSION
#define RADSFM_VERSION "0.0.0"
#endif

namespace nb = nanobind;

namespace radsfm::bindings {
void register_cameras(nb::module_& m);
void register_triangulation(nb::module_& m);
void register_model_io(nb::module_& m);
void register_solvers(nb::module_& m);
void register_localize(nb::module_& m);
void register_known_rotation(nb::module_& m);
void register_report(nb::module_& m);
}  // namespace radsfm::bindings

NB_MODULE(_core, m) {
  m.doc() =
      "radsfm C++ core. COLMAP camera models (projection, unprojection, Jacobians); two-view "
      "triangulation (ITD for division and generic models, Lindstrom's niter2, DLT/midpoint) and "
      "the multi-view track triangulator; COLMAP binary model I/O; the radial-distortion absolute "
      "pose solvers (1D radial P5P, the D/U rational-model upgrade solvers, Sturm and polynomial "
      "eigenvalue root finders); per-image localisation with unknown focal length and rational "
      "distortion (LO-RANSAC, localize_radial) and the rational-model projection; the structured "
      "interior point solver of the known-rotation L-infinity SfM feasibility LP; the reports' "
      "error "
      "statistics.";
  m.attr("__version__") = RADSFM_VERSION;
  radsfm::bindings::register_cameras(m);
  radsfm::bindings::register_triangulation(m);
  radsfm::bindings::register_model_io(m);
  radsfm::bindings::register_solvers(m);
  radsfm::bindings::register_localize(m);
  radsfm::bindings::register_known_rotation(m);
  radsfm::bindings::register_report(m);
}
