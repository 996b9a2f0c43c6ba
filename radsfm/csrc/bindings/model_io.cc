// Bulk COLMAP binary readers (io/colmap_binary.h) as dicts of numpy arrays.
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <optional>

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
        ImagesBinView b;  // only the fields gather_observations reads
        const size_t nf = file_image_ids.shape(0);
        check_shape(points2D_offsets, {static_cast<long>(nf + 1)}, "points2D_offsets");
        check_shape(xy, {-1, 2}, "xy");
        b.num_images = static_cast<int64_t>(nf);
        b.image_ids = file_image_ids.data();
        b.points2D_offsets = points2D_offsets.data();
        b.xy = xy.data();
        if (b.points2D_offsets[nf] != static_cast<int64_t>(xy.shape(0)))
          throw std::invalid_argument("points2D_offsets do not match xy");
        for (size_t i = 0; i < nf; ++i)
          if (b.points2D_offsets[i + 1] < b.points2D_offsets[i] || b.points2D_offsets[0] != 0)
            throw std::invalid_argument("points2D_offsets must start at 0 and not decrease");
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
  m.def(
      "write_images_bin",
      [](const std::string& path, const CArray<uint32_t>& image_ids, const CArray<double>& qvec,
         const CArray<double>& tvec, const CArray<uint32_t>& camera_ids,
         const std::vector<std::string>& names,
         const std::optional<CArray<int64_t>>& points2D_offsets, const CArray<double>& xy,
         const CArray<int64_t>& point3D_ids) {
        const long n = static_cast<long>(image_ids.shape(0));
        check_shape(qvec, {n, 4}, "qvec");
        check_shape(tvec, {n, 3}, "tvec");
        check_shape(camera_ids, {n}, "camera_ids");
        if (static_cast<long>(names.size()) != n)
          throw std::invalid_argument("write_images_bin: one name per image");
        ImagesBinView v;
        v.num_images = n;
        v.image_ids = image_ids.data(), v.qvec = qvec.data(), v.tvec = tvec.data();
        v.camera_ids = camera_ids.data(), v.names = &names;
        if (points2D_offsets) {
          check_shape(*points2D_offsets, {n + 1}, "points2D_offsets");
          const int64_t* off = points2D_offsets->data();
          const long k = static_cast<long>(off[n]);
          if (off[0] != 0 || k < 0) throw std::invalid_argument("points2D_offsets must start at 0");
          for (long i = 0; i < n; ++i)
            if (off[i + 1] < off[i])
              throw std::invalid_argument("points2D_offsets must not decrease");
          check_shape(xy, {k, 2}, "xy");
          check_shape(point3D_ids, {k}, "point3D_ids");
          v.points2D_offsets = off, v.xy = xy.data(), v.point3D_ids = point3D_ids.data();
        }
        nb::gil_scoped_release release;
        return write_images_bin(path, v);
      },
      nb::arg("path"), nb::arg("image_ids"), nb::arg("qvec"), nb::arg("tvec"),
      nb::arg("camera_ids"), nb::arg("names"), nb::arg("points2D_offsets").none(), nb::arg("xy"),
      nb::arg("point3D_ids"),
      "Write COLMAP images.bin from flat arrays (read_images_bin's; point3D_ids -1: none). "
      "points2D_offsets None: every image without points2D (xy, point3D_ids ignored). Returns "
      "the number of images.");
  m.def(
      "write_points3D_bin",
      [](const std::string& path, const CArray<int64_t>& point3D_ids, const CArray<double>& xyz,
         const CArray<uint8_t>& rgb, const CArray<double>& error,
         const CArray<int64_t>& track_offsets, const CArray<uint32_t>& track_image_ids,
         const CArray<uint32_t>& track_point2D_idxs, const std::optional<CArray<bool>>& keep_point,
         const std::optional<CArray<bool>>& keep_obs) {
        const long n = static_cast<long>(point3D_ids.shape(0));
        check_shape(xyz, {n, 3}, "xyz");
        check_shape(rgb, {n, 3}, "rgb");
        check_shape(error, {n}, "error");
        check_shape(track_offsets, {n + 1}, "track_offsets");
        const int64_t* off = track_offsets.data();
        const long m = static_cast<long>(off[n]);
        if (off[0] != 0) throw std::invalid_argument("track_offsets must start at 0");
        for (long i = 0; i < n; ++i)
          if (off[i + 1] < off[i]) throw std::invalid_argument("track_offsets must not decrease");
        check_shape(track_image_ids, {m}, "track_image_ids");
        check_shape(track_point2D_idxs, {m}, "track_point2D_idxs");
        Points3DBinView v;
        v.num_points = n;
        v.point3D_ids = point3D_ids.data(), v.xyz = xyz.data(), v.rgb = rgb.data();
        v.error = error.data(), v.track_offsets = off;
        v.track_image_ids = track_image_ids.data();
        v.track_point2D_idxs = track_point2D_idxs.data();
        if (keep_point) {
          check_shape(*keep_point, {n}, "keep_point");
          v.keep_point = reinterpret_cast<const uint8_t*>(keep_point->data());
        }
        if (keep_obs) {
          check_shape(*keep_obs, {m}, "keep_obs");
          v.keep_obs = reinterpret_cast<const uint8_t*>(keep_obs->data());
        }
        nb::gil_scoped_release release;
        return write_points3D_bin(path, v);
      },
      nb::arg("path"), nb::arg("point3D_ids"), nb::arg("xyz"), nb::arg("rgb"), nb::arg("error"),
      nb::arg("track_offsets"), nb::arg("track_image_ids"), nb::arg("track_point2D_idxs"),
      nb::arg("keep_point").none() = nb::none(), nb::arg("keep_obs").none() = nb::none(),
      "Write COLMAP points3D.bin from flat arrays (read_points3D_bin's, tracks in CSR form): "
      "only the points with keep_point and, of their tracks, the elements with keep_obs (None: "
      "all). Returns the number of points written.");
  m.def(
      "check_tracks",
      [](const CArray<uint32_t>& image_ids, const CArray<int64_t>& points2D_offsets,
         const CArray<int64_t>& links, const CArray<int64_t>& point3D_ids,
         const CArray<double>& xyz, const CArray<int64_t>& track_offsets,
         const CArray<uint32_t>& track_image_ids, const CArray<uint32_t>& track_point2D_idxs) {
        const long ni = static_cast<long>(image_ids.shape(0));
        check_shape(points2D_offsets, {ni + 1}, "points2D_offsets");
        check_shape(links, {static_cast<long>(points2D_offsets.data()[ni])}, "point3D links");
        const long n = static_cast<long>(point3D_ids.shape(0));
        check_shape(xyz, {n, 3}, "xyz");
        check_shape(track_offsets, {n + 1}, "track_offsets");
        const long m = static_cast<long>(track_offsets.data()[n]);
        check_shape(track_image_ids, {m}, "track_image_ids");
        check_shape(track_point2D_idxs, {m}, "track_point2D_idxs");
        ImagesBinView iv;
        iv.num_images = ni, iv.image_ids = image_ids.data();
        iv.points2D_offsets = points2D_offsets.data(), iv.point3D_ids = links.data();
        Points3DBinView pv;
        pv.num_points = n, pv.point3D_ids = point3D_ids.data(), pv.xyz = xyz.data();
        pv.track_offsets = track_offsets.data(), pv.track_image_ids = track_image_ids.data();
        pv.track_point2D_idxs = track_point2D_idxs.data();
        TrackCheck c;
        {
          nb::gil_scoped_release release;
          c = check_tracks(iv, pv);
        }
        return nb::make_tuple(c.code, c.index, c.other);
      },
      nb::arg("image_ids"), nb::arg("points2D_offsets"), nb::arg("links"), nb::arg("point3D_ids"),
      nb::arg("xyz"), nb::arg("track_offsets"), nb::arg("track_image_ids"),
      nb::arg("track_point2D_idxs"),
      "Consistency of the tracks (points3D.bin's arrays) with images.bin's (links: each "
      "point2D's point3D id, -1 none), kind by kind; returns (code, index, other): 0 consistent, "
      "1 non-finite point (index: the point, other: how many), 2 track element in an unknown "
      "image, 3 point2D index out of range, 4 observation listed twice (index, other: the two "
      "track elements), 5 point2D linking another point3D (index: the track element).");
}

}  // namespace radsfm::bindings
