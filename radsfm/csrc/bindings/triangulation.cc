#include <nanobind/nanobind.h>
namespace nb = nanobind;
namespace radsfm::bindings {
void register_triangulation(nb::module_& m) {}
}  // namespace radsfm::bindings
