// Bulk readers of COLMAP's binary model files (images.bin, points3D.bin) into flat arrays, so that
// millions of observations reach the core without a per-observation Python loop. Format as written
// by COLMAP 3.x and 4.x (little endian):
//   images.bin:   u64 n; per image: u32 image_id, f64 qvec[4] (w,x,y,z), f64 tvec[3],
//                 u32 camera_id, name '\0'-terminated, u64 num_points2D,
//                 num_points2D x (f64 x, f64 y, u64 point3D_id)
//   points3D.bin: u64 n; per point: u64 point3D_id, f64 xyz[3], u8 rgb[3], f64 error,
//                 u64 track_length, track_length x (u32 image_id, u32 point2D_idx)
// Truncated or inconsistent files throw std::runtime_error naming the file and the record.
// The writers emit the same layout from flat arrays (COLMAP's WriteImagesBinary /
// WritePoints3DBinary), so a command that changes only points and tracks writes its model without
// building a pycolmap reconstruction.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace radsfm {

struct ImagesBin {
  std::vector<uint32_t> image_ids, camera_ids;
  std::vector<double> qvec, tvec;  // 4 / 3 per image
  std::vector<std::string> names;
  std::vector<int64_t> points2D_offsets;  // num_images + 1
  std::vector<double> xy;                 // 2 per point2D
  std::vector<int64_t> point3D_ids;       // per point2D, -1 if none
};

struct Points3DBin {
  std::vector<int64_t> point3D_ids;
  std::vector<double> xyz;   // 3 per point
  std::vector<uint8_t> rgb;  // 3 per point
  std::vector<double> error;
  std::vector<int64_t> track_offsets;  // num_points + 1
  std::vector<uint32_t> track_image_ids, track_point2D_idxs;
};

ImagesBin read_images_bin(const std::string& path);

Points3DBin read_points3D_bin(const std::string& path);

// Flat, borrowed views of the two files' records for the writers and check_tracks (n records;
// arrays laid out as in ImagesBin / Points3DBin).
struct ImagesBinView {
  int64_t num_images = 0;
  const uint32_t* image_ids = nullptr;
  const double* qvec = nullptr;
  const double* tvec = nullptr;
  const uint32_t* camera_ids = nullptr;
  const std::vector<std::string>* names = nullptr;
  const int64_t* points2D_offsets = nullptr;  // nullptr: every image written without points2D
  const double* xy = nullptr;
  const int64_t* point3D_ids = nullptr;  // -1: none (written as 2^64 - 1)
};
struct Points3DBinView {
  int64_t num_points = 0;
  const int64_t* point3D_ids = nullptr;
  const double* xyz = nullptr;
  const uint8_t* rgb = nullptr;
  const double* error = nullptr;
  const int64_t* track_offsets = nullptr;
  const uint32_t* track_image_ids = nullptr;
  const uint32_t* track_point2D_idxs = nullptr;
  const uint8_t* keep_point = nullptr;  // nullptr: every point; else only points with keep_point
  const uint8_t* keep_obs = nullptr;    // nullptr: every track element; else only the kept ones
};

// Writes the file (one buffer, one write); throws std::runtime_error if it cannot. Returns the
// number of records written.
int64_t write_images_bin(const std::string& path, const ImagesBinView& images);
int64_t write_points3D_bin(const std::string& path, const Points3DBinView& points);

// The consistency of the tracks with the images, as COLMAP's reader assumes it, checked kind by
// kind over the whole model (the first offence of the first kind found is reported):
// 1 a non-finite point (index: the point, other: how many), 2 a track element in an image that
// images.bin lacks, 3 a point2D index beyond its image's points2D, 4 an observation listed twice
// (index, other: the first two track elements that list it), 5 a track element whose point2D links
// another point3D id (or none). index: the track element unless said otherwise; 0: consistent.
struct TrackCheck {
  int code = 0;
  int64_t index = -1, other = -1;
};
TrackCheck check_tracks(const ImagesBinView& images, const Points3DBinView& points);

// Observations of the tracks as dense image indices and pixels, gathered from images.bin's
// points2D: for track element (image_id, point2D_idx), its row in `registered_ids` (sorted ids of
// the images with a pose) and its xy. Returns 0, or on the first bad element (its index in *bad):
// 1 image not in images.bin, 2 point2D_idx out of range, 3 image without pose, 4 non-finite xy.
int gather_observations(const ImagesBinView& images, const std::vector<int64_t>& registered_ids,
                        const uint32_t* track_image_ids, const uint32_t* track_point2D_idxs,
                        int64_t num_obs, int32_t* obs_image_index, double* obs_xy, int64_t* bad);

}  // namespace radsfm
