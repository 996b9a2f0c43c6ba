#include <nanobind/nanobind.h>
namespace nb = nanobind;
namespace radsfm::bindings {
void register_model_io(nb::module_& m) {}
}  // namespace radsfm::bindings
