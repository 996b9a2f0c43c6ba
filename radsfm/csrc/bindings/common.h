// Shared helpers of the binding files: numpy <-> C++ arrays.
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <stdexcept>
#include <string>
#include <vector>

namespace radsfm::bindings {

namespace nb = nanobind;

template <typename T>
using CArray = nb::ndarray<const T, nb::c_contig, nb::device::cpu>;

template <typename T>
using NpArray = nb::ndarray<nb::numpy, T>;

// Hands a vector to numpy without copying (numpy owns it through a capsule).
template <typename T>
NpArray<T> to_numpy(std::vector<T>&& v, std::vector<size_t> shape) {
  size_t total = 1;
  for (size_t s : shape) total *= s;
  if (total != v.size()) throw std::logic_error("to_numpy: shape does not match the data");
  auto* heap = new std::vector<T>(std::move(v));
  nb::capsule owner(heap, [](void* p) noexcept { delete static_cast<std::vector<T>*>(p); });
  return NpArray<T>(heap->data(), shape.size(), shape.data(), owner);
}

// Checks an input array's shape: dims of -1 match anything.
template <typename A>
void check_shape(const A& a, std::initializer_list<long> dims, const char* name) {
  bool ok = a.ndim() == dims.size();
  size_t i = 0;
  for (long d : dims) {
    if (!ok) break;
    ok = d < 0 || static_cast<long>(a.shape(i)) == d;
    ++i;
  }
  if (!ok) {
    std::string want = "(";
    for (long d : dims) want += (d < 0 ? std::string("N") : std::to_string(d)) + ",";
    want.back() = ')';
    throw std::invalid_argument(std::string(name) + " must have shape " + want);
  }
}

}  // namespace radsfm::bindings
