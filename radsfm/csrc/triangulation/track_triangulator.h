// Multi-view re-triangulation of COLMAP tracks, robust and distortion-aware.
//
// Per track (observations x_i in images i, poses and cameras known), LO-RANSAC over pairs:
//  1. two-view hypotheses over pairs of views: all pairs, widest baseline first, when
//     n(n-1)/2 <= max_pairs; otherwise distinct pairs drawn with a per-track RNG seeded from
//     (seed, track index), so the result does not depend on the thread count, biased to wide
//     baselines. ITD (paper 000), Lindstrom's niter2 on undistorted points, or DLT; each must be
//     in front of both cameras with a triangulation angle >= min_tri_angle_deg;
//  2. MSAC score of each hypothesis on all the track's observations, by the distorted reprojection
//     error in pixels: sum_i min(e_i^2, max_error^2), with an early exit once it cannot beat the
//     best hypothesis so far (more outliers, or as many with a partial sum already above its);
//  3. local optimisation on every new best hypothesis (more inliers, then lower MSAC), once per
//     inlier set (a hypothesis's, or one a refinement settled on) and at most lo_candidates
//     times: Levenberg-Marquardt on its inliers
//     (lo_iterations steps, inliers re-selected until stable, at most 3 rounds), re-scored; the
//     best refined point wins: most inliers, then lowest MSAC (prefer_inliers, COLMAP's support
//     measure), or lowest MSAC;
//  4. adaptive stop for every track: once N = log(1 - confidence) / log(1 - w^2) pairs were drawn
//     for the best inlier ratio w (N = 0 when every observation is an inlier: the first pair that
//     explains the whole track ends the search), at least min_pairs for sampled tracks (unless,
//     with refinement, a refined point already has every observation as inlier: nothing can
//     beat it), at most max_pairs valid hypotheses; the winner is refined once more, to
//     convergence (unless its local optimisation already converged on a stable inlier set), and
//     a winner with one near miss (max_error <= e < 2 max_error) once more with it among its
//     inliers, kept if that gains inliers and lowers the MSAC cost (bistable inlier sets, see
//     grow_inlier_set);
//  5. a track is kept when >= 2 inliers remain with a triangulation angle >= min_tri_angle_deg
//  among
//     them; the other observations are outliers (to detach). Failed tracks carry a status.
//
// Inner loops (scoring, LM) run on ViewKernel (views.h): poses, centres and the camera's projector
// resolved once per view and call, so no model dispatch, virtual call or allocation per
// observation; the worker's scratch buffers are reused across tracks.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <vector>

#include "optim/point_refinement.h"
#include "triangulation/itd.h"
#include "triangulation/views.h"

namespace radsfm {

enum class TriangulationMethod : int { kITD = 0, kLindstrom = 1, kDLT = 2 };

enum class TrackStatus : int8_t {
  kOk = 0,
  kTooShort = 1,       // fewer than 2 observations (in distinct images)
  kNoValidPair = 2,    // no pair gave a point in front of both views with enough angle
  kTooFewInliers = 3,  // fewer than 2 observations within max_error
  kSmallAngle = 4,     // no pair / no refined inlier set spans min_tri_angle_deg
  kRefineFailed = 5,   // the refined point left the domain of a camera
};

// Names of the TrackStatus codes, indexed by the code (_core.track_status_names()).
inline constexpr const char* kTrackStatusNames[] = {
    "ok", "too_short", "no_valid_pair", "too_few_inliers", "small_angle", "refine_failed",
};
inline constexpr int kNumTrackStatuses =
    static_cast<int>(sizeof(kTrackStatusNames) / sizeof(kTrackStatusNames[0]));
static_assert(kNumTrackStatuses == static_cast<int>(TrackStatus::kRefineFailed) + 1,
              "one name per TrackStatus");
inline const char* track_status_name(TrackStatus s) {
  return kTrackStatusNames[static_cast<int>(s)];
}

struct TrackTriangulationOptions {
  TriangulationMethod method = TriangulationMethod::kITD;
  ITDOptions itd;
  double max_error_px = 4.0;       // MSAC threshold and inlier test (px, distorted image)
  double min_tri_angle_deg = 1.5;  // minimum triangulation angle (degrees)
  bool refine = true;              // multi-view LM refinement of the inliers
  int max_pairs = 30;              // pair hypotheses per track (all pairs below this)
  bool prefer_inliers = true;      // rank refined candidates by inlier count, then MSAC
  int min_pairs = 6;               // sampled (long) tracks: at least this many pairs ...
  double confidence = 0.9999;      // ... then stop once RANSAC's bound log(1-c)/log(1-w^2) is met
  int lo_candidates = 10;          // local optimisations per track at most (one per new best)
  int lo_iterations = 3;           // LM iterations per local optimisation
  bool force_generic_itd = false;  // use generic ITD even for division/pinhole cameras (tests)
  uint64_t seed = 0;
  int num_threads = 0;  // 0 = all hardware threads
  PointRefinementOptions refinement;
  void check() const;  // throws std::invalid_argument naming the option
};

struct TrackTriangulationStats {
  std::vector<int64_t> itd_iteration_histogram;  // [k] = number of ITD calls that took k iterations
  int64_t itd_calls = 0;
  int64_t itd_not_converged = 0;  // hit max_iterations
  int64_t itd_failed = 0;         // solver failure (degenerate geometry)
  int64_t hypotheses = 0;         // pair hypotheses evaluated
  int64_t rejected_cheirality = 0;
  int64_t rejected_angle = 0;
  int64_t scored = 0;             // hypotheses scored on the track (valid ones)
  int64_t lo_runs = 0;            // local optimisations (new best on an unrefined inlier set)
  int64_t final_refinements = 0;  // winners refined to convergence (LO not already converged)
  int64_t lm_runs = 0;            // LM solves (LO and final, each inlier re-selection round)
  int64_t lm_evaluations = 0;     // cost + Jacobian evaluations of those LM solves
};

// Tracks in CSR form: observations of track k are [offsets[k], offsets[k+1]).
struct TrackSet {
  const int64_t* offsets = nullptr;
  int64_t num_tracks = 0;
  const int32_t* obs_image = nullptr;  // image index per observation
  const double* obs_xy = nullptr;      // 2 doubles per observation (pixels)
};

// Indexed from the range's start: xyz[3 (k - begin) + c], status[k - begin], and per observation
// o of those tracks inlier / error[o - offsets[begin]].
struct TrackTriangulationOutput {
  double* xyz = nullptr;      // 3 per track (NaN for failed tracks)
  int8_t* status = nullptr;   // 1 per track
  uint8_t* inlier = nullptr;  // 1 per observation
  double* error = nullptr;    // 1 per observation: reprojection error of the new point (px)
};

// Triangulates tracks [begin, end) of `tracks`; multi-threaded over tracks.
TrackTriangulationStats triangulate_tracks(const ViewSet& views, const TrackSet& tracks,
                                           int64_t begin, int64_t end,
                                           const TrackTriangulationOptions& options,
                                           const TrackTriangulationOutput& out);

// Reprojection error (px) of given points for every observation of every track (+inf where a point
// cannot be projected, NaN for a non-finite point). Multi-threaded.
void track_reprojection_errors(const ViewSet& views, const TrackSet& tracks, const double* xyz,
                               int num_threads, double* errors);

// Runs fn(begin, end) over [0, n) in chunks on num_threads threads (0 = all).
void parallel_for(int64_t n, int num_threads, int64_t chunk,
                  const std::function<void(int64_t, int64_t)>& fn);

}  // namespace radsfm
