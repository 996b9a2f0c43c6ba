// Bulk COLMAP binary readers (io/colmap_binary.h) as dicts of numpy arrays.
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include "bindings/common.h"
#include "io/colmap_binary.h"

namespace radsfm::bindings {

void register_model_io(nb::module_& m) {
  m.def(
      "read_images_bin",
      [](const std::string& path) {
        ImagesBin b;
        {
          nb::gil_scoped_release release;
          b = read_images_bin(path);
        }
        const size_t n = b.image_ids.size(), k = b.point3D_ids.size();
        nb::dict d;
        d["image_ids"] = to_numpy(std::move(b.image_ids), {n});
        d["camera_ids"] = to_numpy(std::move(b.camera_ids), {n});
        d["qvec"] = to_numpy(std::move(b.qvec), {n, 4});
        d["tvec"] = to_numpy(std::move(b.tvec), {n, 3});
        d["names"] = b.names;
        d["points2D_offsets"] = to_numpy(std::move(b.points2D_offsets), {n + 1});
        d["xy"] = to_numpy(std::move(b.xy), {k, 2});
        d["point3D_ids"] = to_numpy(std::move(b.point3D_ids), {k});
        return d;
      },
      nb::arg("path"), "Read COLMAP images.bin into flat arrays (points2D in CSR form).");
  m.def(
      "read_points3D_bin",
      [](const std::string& path) {
        Points3DBin b;
        {
          nb::gil_scoped_release release;
          b = read_points3D_bin(path);
        }
        const size_t n = b.point3D_ids.size(), k = b.track_image_ids.size();
        nb::dict d;
        d["point3D_ids"] = to_numpy(std::move(b.point3D_ids), {n});
        d["xyz"] = to_numpy(std::move(b.xyz), {n, 3});
        d["rgb"] = to_numpy(std::move(b.rgb), {n, 3});
        d["error"] = to_numpy(std::move(b.error), {n});
        d["track_offsets"] = to_numpy(std::move(b.track_offsets), {n + 1});
        d["track_image_ids"] = to_numpy(std::move(b.track_image_ids), {k});
        d["track_point2D_idxs"] = to_numpy(std::move(b.track_point2D_idxs), {k});
        return d;
      },
      nb::arg("path"), "Read COLMAP points3D.bin into flat arrays (tracks in CSR form).");
}

}  // namespace radsfm::bindings
