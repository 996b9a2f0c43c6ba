// The _core extension module: one register_* function per area, defined beside this file.
#include <nanobind/nanobind.h>

namespace nb = nanobind;

namespace radsfm::bindings {
void register_cameras(nb::module_& m);
void register_triangulation(nb::module_& m);
void register_model_io(nb::module_& m);
void register_solvers(nb::module_& m);
void register_localize(nb::module_& m);
void register_known_rotation(nb::module_& m);
}  // namespace radsfm::bindings

NB_MODULE(_core, m) {
  m.doc() = "radsfm C++ core: COLMAP camera models, distortion-aware triangulation (ITD), model I/O";
  m.attr("__version__") = "0.1.0";
  radsfm::bindings::register_cameras(m);
  radsfm::bindings::register_triangulation(m);
  radsfm::bindings::register_model_io(m);
  radsfm::bindings::register_solvers(m);
  radsfm::bindings::register_localize(m);
  radsfm::bindings::register_known_rotation(m);
}
