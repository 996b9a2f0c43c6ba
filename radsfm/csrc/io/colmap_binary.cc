#include "io/colmap_binary.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <stdexcept>
#include <unordered_map>

namespace radsfm {
namespace {

// The whole file in memory, read with bounds checks.
class Reader {
 public:
  explicit Reader(const std::string& path) : path_(path) {
    std::ifstream f(path, std::ios::binary | std::ios::ate);
    if (!f) throw std::runtime_error("cannot open " + path);
    const std::streamsize size = f.tellg();
    f.seekg(0);
    data_.resize(static_cast<size_t>(size));
    if (size > 0 && !f.read(data_.data(), size)) throw std::runtime_error("cannot read " + path);
  }
  template <typename T>
  T get(const char* what) {
    T v;
    need(sizeof(T), what);
    std::memcpy(&v, data_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return v;
  }
  template <typename T>
  void get_n(T* out, size_t n, const char* what) {
    need(sizeof(T) * n, what);
    std::memcpy(out, data_.data() + pos_, sizeof(T) * n);
    pos_ += sizeof(T) * n;
  }
  std::string get_string(const char* what) {
    const void* end = std::memchr(data_.data() + pos_, '\0', data_.size() - pos_);
    if (!end) fail(what);
    const size_t len = static_cast<const char*>(end) - (data_.data() + pos_);
    std::string s(data_.data() + pos_, len);
    pos_ += len + 1;
    return s;
  }
  size_t remaining() const { return data_.size() - pos_; }
  [[noreturn]] void fail(const std::string& what) const {
    throw std::runtime_error(path_ + " is truncated or corrupt (while reading " + what + ")");
  }

 private:
  void need(size_t n, const char* what) {
    if (data_.size() - pos_ < n) fail(what);
  }
  std::string path_;
  std::vector<char> data_;
  size_t pos_ = 0;
};

}  // namespace

ImagesBin read_images_bin(const std::string& path) {
  Reader r(path);
  ImagesBin out;
  const uint64_t n = r.get<uint64_t>("the number of images");
  if (n > r.remaining() / 64) r.fail("the number of images (too large for the file)");
  out.image_ids.reserve(n);
  out.camera_ids.reserve(n);
  out.qvec.resize(4 * n);
  out.tvec.resize(3 * n);
  out.points2D_offsets.reserve(n + 1);
  out.points2D_offsets.push_back(0);
  for (uint64_t i = 0; i < n; ++i) {
    out.image_ids.push_back(r.get<uint32_t>("an image id"));
    r.get_n(&out.qvec[4 * i], 4, "an image rotation");
    r.get_n(&out.tvec[3 * i], 3, "an image translation");
    out.camera_ids.push_back(r.get<uint32_t>("an image camera id"));
    out.names.push_back(r.get_string("an image name"));
    const uint64_t np = r.get<uint64_t>("the number of points2D");
    if (np > r.remaining() / 24) r.fail("the points2D of image " + out.names.back());
    const size_t base = out.point3D_ids.size();
    out.xy.resize(2 * (base + np));
    out.point3D_ids.resize(base + np);
    for (uint64_t k = 0; k < np; ++k) {
      r.get_n(&out.xy[2 * (base + k)], 2, "a point2D");
      const uint64_t id = r.get<uint64_t>("a point2D's point3D id");
      out.point3D_ids[base + k] = id == UINT64_MAX ? -1 : static_cast<int64_t>(id);
    }
    out.points2D_offsets.push_back(static_cast<int64_t>(base + np));
  }
  if (r.remaining() != 0) r.fail("the end of the file (trailing bytes)");
  return out;
}

Points3DBin read_points3D_bin(const std::string& path) {
  Reader r(path);
  Points3DBin out;
  const uint64_t n = r.get<uint64_t>("the number of points3D");
  if (n > r.remaining() / 51) r.fail("the number of points3D (too large for the file)");
  out.point3D_ids.reserve(n);
  out.xyz.resize(3 * n);
  out.rgb.resize(3 * n);
  out.error.reserve(n);
  out.track_offsets.reserve(n + 1);
  out.track_offsets.push_back(0);
  for (uint64_t i = 0; i < n; ++i) {
    out.point3D_ids.push_back(static_cast<int64_t>(r.get<uint64_t>("a point3D id")));
    r.get_n(&out.xyz[3 * i], 3, "a point3D position");
    r.get_n(&out.rgb[3 * i], 3, "a point3D color");
    out.error.push_back(r.get<double>("a point3D error"));
    const uint64_t len = r.get<uint64_t>("a track length");
    if (len > r.remaining() / 8) r.fail("a track");
    const size_t base = out.track_image_ids.size();
    out.track_image_ids.resize(base + len);
    out.track_point2D_idxs.resize(base + len);
    for (uint64_t k = 0; k < len; ++k) {
      out.track_image_ids[base + k] = r.get<uint32_t>("a track element");
      out.track_point2D_idxs[base + k] = r.get<uint32_t>("a track element");
    }
    out.track_offsets.push_back(static_cast<int64_t>(base + len));
  }
  if (r.remaining() != 0) r.fail("the end of the file (trailing bytes)");
  return out;
}

int gather_observations(const ImagesBin& images, const std::vector<int64_t>& registered_ids,
                        const uint32_t* track_image_ids, const uint32_t* track_point2D_idxs,
                        int64_t num_obs, int32_t* obs_image_index, double* obs_xy, int64_t* bad) {
  // image id -> (row in images.bin, dense index or -1); ids are u32 so a hash map is enough.
  std::unordered_map<uint32_t, std::pair<int64_t, int32_t>> rows;
  rows.reserve(images.image_ids.size() * 2);
  for (size_t r = 0; r < images.image_ids.size(); ++r) rows[images.image_ids[r]] = {r, -1};
  for (size_t d = 0; d < registered_ids.size(); ++d) {
    auto it = rows.find(static_cast<uint32_t>(registered_ids[d]));
    if (it != rows.end()) it->second.second = static_cast<int32_t>(d);
  }
  uint32_t last_id = 0;
  std::pair<int64_t, int32_t> last{-1, -1};
  bool have_last = false;
  for (int64_t o = 0; o < num_obs; ++o) {
    const uint32_t id = track_image_ids[o];
    if (!have_last || id != last_id) {
      auto it = rows.find(id);
      if (it == rows.end()) {
        *bad = o;
        return 1;
      }
      last = it->second, last_id = id, have_last = true;
    }
    const int64_t row = last.first;
    const int64_t begin = images.points2D_offsets[row], end = images.points2D_offsets[row + 1];
    const int64_t k = begin + track_point2D_idxs[o];
    if (k >= end) {
      *bad = o;
      return 2;
    }
    if (last.second < 0) {
      *bad = o;
      return 3;
    }
    const double x = images.xy[2 * k], y = images.xy[2 * k + 1];
    if (!std::isfinite(x) || !std::isfinite(y)) {
      *bad = o;
      return 4;
    }
    obs_image_index[o] = last.second;
    obs_xy[2 * o] = x;
    obs_xy[2 * o + 1] = y;
  }
  return 0;
}

}  // namespace radsfm
