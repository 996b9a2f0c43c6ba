// STUB (to be replaced by the camera-model work): exposes nothing yet.
#include <nanobind/nanobind.h>
namespace nb = nanobind;
namespace radsfm::bindings {
void register_cameras(nb::module_& m) {}
}  // namespace radsfm::bindings
