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
      "gather_observations",
      [](const CArray<uint32_t>& file_image_ids, const CArray<int64_t>& points2D_offsets,
         const CArray<double>& xy, const CArray<int64_t>& registered_ids,
         const CArray<uint32_t>& track_image_ids, const CArray<uint32_t>& track_point2D_idxs) {
        ImagesBin b;  // only the fields gather_observations reads
        const size_t nf = file_image_ids.shape(0);
        check_shape(points2D_offsets, {static_cast<long>(nf + 1)}, "points2D_offsets");
        check_shape(xy, {-1, 2}, "xy");
        b.image_ids.assign(file_image_ids.data(), file_image_ids.data() + nf);
        b.points2D_offsets.assign(points2D_offsets.data(), points2D_offsets.data() + nf + 1);
        b.xy.assign(xy.data(), xy.data() + 2 * xy.shape(0));
        if (b.points2D_offsets.back() != static_cast<int64_t>(xy.shape(0)))
          throw std::invalid_argument("points2D_offsets do not match xy");
        std::vector<int64_t> reg(registered_ids.data(),
                                 registered_ids.data() + registered_ids.shape(0));
        const size_t m = track_image_ids.shape(0);
        check_shape(track_point2D_idxs, {static_cast<long>(m)}, "track_point2D_idxs");
        std::vector<int32_t> idx(m);
        std::vector<double> out_xy(2 * m);
        int64_t bad = -1;
        int code;
        {
          nb::gil_scoped_release release;
          code = gather_observations(b, reg, track_image_ids.data(), track_point2D_idxs.data(),
                                     static_cast<int64_t>(m), idx.data(), out_xy.data(), &bad);
        }
        return nb::make_tuple(code, bad, to_numpy(std::move(idx), {m}),
                              to_numpy(std::move(out_xy), {m, 2}));
      },
      nb::arg("file_image_ids"), nb::arg("points2D_offsets"), nb::arg("xy"),
      nb::arg("registered_ids"), nb::arg("track_image_ids"), nb::arg("track_point2D_idxs"),
      "Dense image index and pixel of every track element; returns (code, first_bad, "
      "obs_image_index, obs_xy) with code 0 ok, 1 unknown image, 2 point2D_idx out of range, "
      "3 image without pose, 4 non-finite xy.");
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
