#include "io/colmap_binary.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <stdexcept>
#include <unordered_map>

namespace radsfm {
namespace {

// The whole file in memory (not zero-filled first: the read fills it), read with bounds checks.
class Reader {
 public:
  explicit Reader(const std::string& path) : path_(path) {
    std::FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) throw std::runtime_error("cannot open " + path);
    std::fseek(f, 0, SEEK_END);
    const long size = std::ftell(f);
    std::fseek(f, 0, SEEK_SET);
    if (size < 0) {
      std::fclose(f);
      throw std::runtime_error("cannot read " + path);
    }
    size_ = static_cast<size_t>(size);
    data_.reset(new char[size_ + 1]);
    const size_t got = size_ > 0 ? std::fread(data_.get(), 1, size_, f) : 0;
    std::fclose(f);
    if (got != size_) throw std::runtime_error("cannot read " + path);
  }
  template <typename T>
  T get(const char* what) {
    T v;
    need(sizeof(T), what);
    std::memcpy(&v, data_.get() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return v;
  }
  template <typename T>
  void get_n(T* out, size_t n, const char* what) {
    need(sizeof(T) * n, what);
    std::memcpy(out, data_.get() + pos_, sizeof(T) * n);
    pos_ += sizeof(T) * n;
  }
  void skip(size_t n, const char* what) {
    need(n, what);
    pos_ += n;
  }
  const char* here() const { return data_.get() + pos_; }
  std::string get_string(const char* what) {
    const void* end = std::memchr(data_.get() + pos_, '\0', size_ - pos_);
    if (!end) fail(what);
    const size_t len = static_cast<const char*>(end) - (data_.get() + pos_);
    std::string s(data_.get() + pos_, len);
    pos_ += len + 1;
    return s;
  }
  void skip_string(const char* what) {
    const void* end = std::memchr(data_.get() + pos_, '\0', size_ - pos_);
    if (!end) fail(what);
    pos_ = static_cast<size_t>(static_cast<const char*>(end) - data_.get()) + 1;
  }
  size_t remaining() const { return size_ - pos_; }
  void rewind() { pos_ = 0; }
  [[noreturn]] void fail(const std::string& what) const {
    throw std::runtime_error(path_ + " is truncated or corrupt (while reading " + what + ")");
  }

 private:
  void need(size_t n, const char* what) {
    if (size_ - pos_ < n) fail(what);
  }
  std::string path_;
  std::unique_ptr<char[]> data_;
  size_t size_ = 0, pos_ = 0;
};

// Sizes of a record kind's variable part, from a first pass over the file, so that the second
// pass fills arrays allocated once at their final size (no growth, no copies).
constexpr size_t kImageHeader = 4 + 8 * 4 + 8 * 3 + 4;  // id, qvec, tvec, camera id
constexpr size_t kPoint2D = 8 * 2 + 8;                  // x, y, point3D id
constexpr size_t kPointHeader = 8 + 8 * 3 + 3 + 8;      // id, xyz, rgb, error
constexpr size_t kTrackElement = 4 + 4;                 // image id, point2D idx

}  // namespace

ImagesBin read_images_bin(const std::string& path) {
  Reader r(path);
  ImagesBin out;
  const uint64_t n = r.get<uint64_t>("the number of images");
  if (n > r.remaining() / 64) r.fail("the number of images (too large for the file)");
  uint64_t total = 0;
  for (uint64_t i = 0; i < n; ++i) {
    r.skip(kImageHeader, "an image's id, pose and camera id");
    const char* name = r.here();  // NUL-terminated inside the file's buffer once skipped
    r.skip_string("an image name");
    const uint64_t np = r.get<uint64_t>("the number of points2D");
    if (np > r.remaining() / kPoint2D) r.fail(std::string("the points2D of image ") + name);
    r.skip(np * kPoint2D, "the points2D");
    total += np;
  }
  if (r.remaining() != 0) r.fail("the end of the file (trailing bytes)");
  r.rewind();
  r.get<uint64_t>("the number of images");
  out.image_ids.resize(n);
  out.camera_ids.resize(n);
  out.qvec.resize(4 * n);
  out.tvec.resize(3 * n);
  out.names.reserve(n);
  out.points2D_offsets.resize(n + 1);
  out.xy.resize(2 * total);
  out.point3D_ids.resize(total);
  size_t base = 0;
  out.points2D_offsets[0] = 0;
  for (uint64_t i = 0; i < n; ++i) {
    out.image_ids[i] = r.get<uint32_t>("an image id");
    r.get_n(&out.qvec[4 * i], 4, "an image rotation");
    r.get_n(&out.tvec[3 * i], 3, "an image translation");
    out.camera_ids[i] = r.get<uint32_t>("an image camera id");
    out.names.push_back(r.get_string("an image name"));
    const uint64_t np = r.get<uint64_t>("the number of points2D");
    const char* p = r.here();
    r.skip(np * kPoint2D, "the points2D");
    double* xy = &out.xy[2 * base];
    int64_t* ids = &out.point3D_ids[base];
    for (uint64_t k = 0; k < np; ++k, p += kPoint2D) {
      uint64_t id;
      std::memcpy(xy + 2 * k, p, 16);
      std::memcpy(&id, p + 16, 8);
      ids[k] = id == UINT64_MAX ? -1 : static_cast<int64_t>(id);
    }
    base += np;
    out.points2D_offsets[i + 1] = static_cast<int64_t>(base);
  }
  return out;
}

Points3DBin read_points3D_bin(const std::string& path) {
  Reader r(path);
  Points3DBin out;
  const uint64_t n = r.get<uint64_t>("the number of points3D");
  if (n > r.remaining() / 51) r.fail("the number of points3D (too large for the file)");
  uint64_t total = 0;
  for (uint64_t i = 0; i < n; ++i) {
    r.skip(kPointHeader, "a point3D");
    const uint64_t len = r.get<uint64_t>("a track length");
    if (len > r.remaining() / kTrackElement) r.fail("a track");
    r.skip(len * kTrackElement, "a track");
    total += len;
  }
  if (r.remaining() != 0) r.fail("the end of the file (trailing bytes)");
  r.rewind();
  r.get<uint64_t>("the number of points3D");
  out.point3D_ids.resize(n);
  out.xyz.resize(3 * n);
  out.rgb.resize(3 * n);
  out.error.resize(n);
  out.track_offsets.resize(n + 1);
  out.track_image_ids.resize(total);
  out.track_point2D_idxs.resize(total);
  size_t base = 0;
  out.track_offsets[0] = 0;
  for (uint64_t i = 0; i < n; ++i) {
    out.point3D_ids[i] = static_cast<int64_t>(r.get<uint64_t>("a point3D id"));
    r.get_n(&out.xyz[3 * i], 3, "a point3D position");
    r.get_n(&out.rgb[3 * i], 3, "a point3D color");
    out.error[i] = r.get<double>("a point3D error");
    const uint64_t len = r.get<uint64_t>("a track length");
    const char* p = r.here();
    r.skip(len * kTrackElement, "a track");
    for (uint64_t k = 0; k < len; ++k, p += kTrackElement) {
      std::memcpy(&out.track_image_ids[base + k], p, 4);
      std::memcpy(&out.track_point2D_idxs[base + k], p + 4, 4);
    }
    base += len;
    out.track_offsets[i + 1] = static_cast<int64_t>(base);
  }
  return out;
}

namespace {

// An output file's bytes, appended in order and written at once.
class Writer {
 public:
  explicit Writer(size_t size) : data_(new char[size]), size_(size) {}
  template <typename T>
  void put(const T& v) {
    put_n(&v, 1);
  }
  template <typename T>
  void put_n(const T* v, size_t n) {
    std::memcpy(data_.get() + pos_, v, sizeof(T) * n);
    pos_ += sizeof(T) * n;
  }
  // The next n bytes, for the caller to fill.
  char* reserve(size_t n) {
    char* p = data_.get() + pos_;
    pos_ += n;
    return p;
  }
  void put_bytes(const char* p, size_t n) {
    std::memcpy(data_.get() + pos_, p, n);
    pos_ += n;
  }
  void write(const std::string& path) const {
    if (pos_ != size_) throw std::logic_error("colmap_binary: written size mismatch");
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) throw std::runtime_error("cannot create " + path);
    const bool ok = std::fwrite(data_.get(), 1, size_, f) == size_;
    if (std::fclose(f) != 0 || !ok) throw std::runtime_error("cannot write " + path);
  }

 private:
  std::unique_ptr<char[]> data_;
  size_t size_, pos_ = 0;
};

}  // namespace

int64_t write_images_bin(const std::string& path, const ImagesBinView& v) {
  const int64_t n = v.num_images;
  if (!v.names || static_cast<int64_t>(v.names->size()) != n)
    throw std::invalid_argument("write_images_bin: one name per image");
  auto count = [&](int64_t i) -> uint64_t {
    return v.points2D_offsets
               ? static_cast<uint64_t>(v.points2D_offsets[i + 1] - v.points2D_offsets[i])
               : 0;
  };
  size_t size = 8;
  for (int64_t i = 0; i < n; ++i)
    size += kImageHeader + (*v.names)[i].size() + 1 + 8 + count(i) * kPoint2D;
  Writer w(size);
  w.put<uint64_t>(static_cast<uint64_t>(n));
  for (int64_t i = 0; i < n; ++i) {
    w.put(v.image_ids[i]);
    w.put_n(v.qvec + 4 * i, 4);
    w.put_n(v.tvec + 3 * i, 3);
    w.put(v.camera_ids[i]);
    const std::string& name = (*v.names)[i];
    w.put_bytes(name.c_str(), name.size() + 1);
    const uint64_t np = count(i);
    w.put(np);
    if (np == 0) continue;
    const int64_t p0 = v.points2D_offsets[i];
    char* out = w.reserve(np * kPoint2D);
    for (uint64_t k = 0; k < np; ++k, out += kPoint2D) {
      const int64_t id = v.point3D_ids[p0 + k];
      const uint64_t u = id < 0 ? UINT64_MAX : static_cast<uint64_t>(id);
      std::memcpy(out, v.xy + 2 * (p0 + k), 16);
      std::memcpy(out + 16, &u, 8);
    }
  }
  w.write(path);
  return n;
}

int64_t write_points3D_bin(const std::string& path, const Points3DBinView& v) {
  auto kept_point = [&](int64_t i) { return !v.keep_point || v.keep_point[i]; };
  auto kept_obs = [&](int64_t o) { return !v.keep_obs || v.keep_obs[o]; };
  size_t size = 8;
  uint64_t points = 0;
  for (int64_t i = 0; i < v.num_points; ++i) {
    if (!kept_point(i)) continue;
    ++points;
    size += kPointHeader + 8;
    for (int64_t o = v.track_offsets[i]; o < v.track_offsets[i + 1]; ++o)
      size += kept_obs(o) ? kTrackElement : 0;
  }
  Writer w(size);
  w.put(points);
  for (int64_t i = 0; i < v.num_points; ++i) {
    if (!kept_point(i)) continue;
    w.put<uint64_t>(static_cast<uint64_t>(v.point3D_ids[i]));
    w.put_n(v.xyz + 3 * i, 3);
    w.put_n(v.rgb + 3 * i, 3);
    w.put(v.error[i]);
    uint64_t len = 0;
    for (int64_t o = v.track_offsets[i]; o < v.track_offsets[i + 1]; ++o) len += kept_obs(o);
    w.put(len);
    char* out = w.reserve(len * kTrackElement);
    for (int64_t o = v.track_offsets[i]; o < v.track_offsets[i + 1]; ++o) {
      if (!kept_obs(o)) continue;
      std::memcpy(out, v.track_image_ids + o, 4);
      std::memcpy(out + 4, v.track_point2D_idxs + o, 4);
      out += kTrackElement;
    }
  }
  w.write(path);
  return static_cast<int64_t>(points);
}

namespace {

// Row in images.bin of each of the n image ids (-1: not there). u32 ids: a table when they are
// small, as they are in practice, else a hash map. check_tracks and gather_observations share it.
std::vector<int64_t> image_rows(const ImagesBinView& images, const uint32_t* ids, int64_t n) {
  uint32_t max_id = 0;
  for (int64_t r = 0; r < images.num_images; ++r) max_id = std::max(max_id, images.image_ids[r]);
  std::vector<int64_t> row(static_cast<size_t>(n));
  constexpr uint32_t kMaxTable = 1u << 24;
  if (max_id < kMaxTable) {
    std::vector<int32_t> table(static_cast<size_t>(max_id) + 1, -1);
    for (int64_t r = 0; r < images.num_images; ++r)
      table[images.image_ids[r]] = static_cast<int32_t>(r);
    for (int64_t o = 0; o < n; ++o) row[o] = ids[o] <= max_id ? table[ids[o]] : -1;
  } else {
    std::unordered_map<uint32_t, int64_t> table;
    table.reserve(2 * static_cast<size_t>(images.num_images));
    for (int64_t r = 0; r < images.num_images; ++r) table[images.image_ids[r]] = r;
    for (int64_t o = 0; o < n; ++o) {
      auto it = table.find(ids[o]);
      row[o] = it == table.end() ? -1 : it->second;
    }
  }
  return row;
}

}  // namespace

TrackCheck check_tracks(const ImagesBinView& images, const Points3DBinView& points) {
  TrackCheck c;
  const int64_t np = points.num_points;
  int64_t bad = 0;
  for (int64_t i = 0; i < np; ++i) {
    const double* x = points.xyz + 3 * i;
    if (std::isfinite(x[0]) && std::isfinite(x[1]) && std::isfinite(x[2])) continue;
    if (bad++ == 0) c.index = i;
  }
  if (bad) {
    c.code = 1, c.other = bad;
    return c;
  }
  const int64_t m = points.track_offsets[np];
  const std::vector<int64_t> row = image_rows(images, points.track_image_ids, m);
  for (int64_t o = 0; o < m; ++o)
    if (row[o] < 0) return TrackCheck{2, o, -1};
  const int64_t* off = images.points2D_offsets;
  for (int64_t o = 0; o < m; ++o)
    if (points.track_point2D_idxs[o] >= off[row[o] + 1] - off[row[o]]) return TrackCheck{3, o, -1};
  // Each (image, point2D) slot once over all tracks: a count per slot; the lowest slot used twice
  // is reported, by its first two track elements.
  const int64_t slots = off[images.num_images];
  std::vector<uint8_t> uses(static_cast<size_t>(slots), 0);
  int64_t twice = -1;
  for (int64_t o = 0; o < m; ++o) {
    const int64_t s = off[row[o]] + points.track_point2D_idxs[o];
    if (uses[s] < 2) ++uses[s];
    if (uses[s] == 2 && (twice < 0 || s < twice)) twice = s;
  }
  if (twice >= 0) {
    c.code = 4;
    for (int64_t o = 0; o < m; ++o) {
      if (off[row[o]] + points.track_point2D_idxs[o] != twice) continue;
      if (c.index < 0) {
        c.index = o;
      } else {
        c.other = o;
        break;
      }
    }
    return c;
  }
  for (int64_t i = 0; i < np; ++i)
    for (int64_t o = points.track_offsets[i]; o < points.track_offsets[i + 1]; ++o)
      if (images.point3D_ids[off[row[o]] + points.track_point2D_idxs[o]] != points.point3D_ids[i])
        return TrackCheck{5, o, -1};
  return c;
}

int gather_observations(const ImagesBinView& images, const std::vector<int64_t>& registered_ids,
                        const uint32_t* track_image_ids, const uint32_t* track_point2D_idxs,
                        int64_t num_obs, int32_t* obs_image_index, double* obs_xy, int64_t* bad) {
  const std::vector<int64_t> row = image_rows(images, track_image_ids, num_obs);
  // dense index of each row of images.bin (-1: no pose)
  std::vector<uint32_t> reg(registered_ids.begin(), registered_ids.end());
  const std::vector<int64_t> reg_row =
      image_rows(images, reg.data(), static_cast<int64_t>(reg.size()));
  std::vector<int32_t> dense(static_cast<size_t>(images.num_images), -1);
  for (size_t d = 0; d < reg.size(); ++d)
    if (reg_row[d] >= 0) dense[reg_row[d]] = static_cast<int32_t>(d);
  for (int64_t o = 0; o < num_obs; ++o) {
    if (row[o] < 0) {
      *bad = o;
      return 1;
    }
    const int64_t begin = images.points2D_offsets[row[o]],
                  end = images.points2D_offsets[row[o] + 1];
    const int64_t k = begin + track_point2D_idxs[o];
    if (k >= end) {
      *bad = o;
      return 2;
    }
    if (dense[row[o]] < 0) {
      *bad = o;
      return 3;
    }
    const double x = images.xy[2 * k], y = images.xy[2 * k + 1];
    if (!std::isfinite(x) || !std::isfinite(y)) {
      *bad = o;
      return 4;
    }
    obs_image_index[o] = dense[row[o]];
    obs_xy[2 * o] = x;
    obs_xy[2 * o + 1] = y;
  }
  return 0;
}

}  // namespace radsfm
