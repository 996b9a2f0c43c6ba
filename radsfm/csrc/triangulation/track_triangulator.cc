#include "triangulation/track_triangulator.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <mutex>
#include <stdexcept>
#include <thread>

#include "misc/random.h"
#include "triangulation/lindstrom.h"
#include "triangulation/linear.h"

namespace radsfm {

void TrackTriangulationOptions::check() const {
  itd.check();
  if (!(max_error_px > 0.0) || !std::isfinite(max_error_px))
    throw std::invalid_argument("max_error must be a positive number of pixels");
  if (!(min_tri_angle_deg >= 0.0) || !(min_tri_angle_deg < 90.0))
    throw std::invalid_argument("min_tri_angle must be in [0, 90) degrees");
  if (max_pairs < 1) throw std::invalid_argument("max_pairs must be >= 1");
  if (lo_candidates < 1) throw std::invalid_argument("lo_candidates must be >= 1");
  if (min_pairs < 1) throw std::invalid_argument("min_pairs must be >= 1");
  if (!(confidence > 0.0 && confidence < 1.0))
    throw std::invalid_argument("confidence must be in (0, 1)");
  if (lo_iterations < 1) throw std::invalid_argument("lo_iterations must be >= 1");
  if (num_threads < 0) throw std::invalid_argument("threads must be >= 0 (0 = all cores)");
}

void parallel_for(int64_t n, int num_threads, int64_t chunk,
                  const std::function<void(int64_t, int64_t)>& fn) {
  if (n <= 0) return;
  int nt = num_threads > 0 ? num_threads : static_cast<int>(std::thread::hardware_concurrency());
  nt = static_cast<int>(std::max<int64_t>(1, std::min<int64_t>(nt, (n + chunk - 1) / chunk)));
  if (nt == 1) {
    fn(0, n);
    return;
  }
  std::atomic<int64_t> next{0};
  std::vector<std::thread> workers;
  std::exception_ptr error;
  std::mutex error_mutex;
  for (int w = 0; w < nt; ++w) {
    workers.emplace_back([&]() {
      try {
        for (;;) {
          const int64_t b = next.fetch_add(chunk);
          if (b >= n) break;
          fn(b, std::min(n, b + chunk));
        }
      } catch (...) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (!error) error = std::current_exception();
      }
    });
  }
  for (auto& w : workers) w.join();
  if (error) std::rethrow_exception(error);
}

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// True if the angle at X between the rays to C1 and C2 is below acos(cos_min) (no acos needed).
bool angle_below(const Eigen::Vector3d& X, const Eigen::Vector3d& C1, const Eigen::Vector3d& C2,
                 double cos_min) {
  const Eigen::Vector3d a = X - C1, b = X - C2;
  const double d = a.dot(b);
  const double nn = a.squaredNorm() * b.squaredNorm();
  // cos = d / sqrt(nn) > cos_min  <=>  (d > 0 and d^2 > cos_min^2 nn) for cos_min >= 0.
  return !(nn > 0.0) || (d > 0.0 && d * d > cos_min * cos_min * nn);
}

bool in_front(const ViewSet& views, int image, const Eigen::Vector3d& X) {
  return (views.R[image] * X + views.t[image])(2) > kMinDepth;
}

// Worker state: scratch buffers reused across tracks, and per-thread statistics.
struct Worker {
  const ViewSet& views;
  const TrackTriangulationOptions& opt;
  TrackTriangulationStats stats;
  std::vector<std::pair<int, int>> pairs;
  struct Hypothesis {
    double score;
    Eigen::Vector3d X;
  };
  std::vector<Hypothesis> hyps;
  std::vector<uint64_t> seen_sets;
  SplitMix64 rng{0};
  int64_t sample_left = 0;
  std::vector<double> err, best_err, cand_err;
  std::vector<int> in_image;
  std::vector<Eigen::Vector2d> in_xy;

  Worker(const ViewSet& v, const TrackTriangulationOptions& o) : views(v), opt(o) {
    stats.itd_iteration_histogram.assign(o.itd.max_iterations + 1, 0);
  }

  // The 3D point of an ITD result between images im1 and im2 (counted in the statistics).
  bool itd_point(const ITDResult& r, int im1, int im2, Eigen::Vector3d* X) {
    ++stats.itd_calls;
    if (r.status == ITDStatus::kFailed) {
      ++stats.itd_failed;
      return false;
    }
    if (r.status == ITDStatus::kMaxIterations) ++stats.itd_not_converged;
    ++stats.itd_iteration_histogram[std::min<int>(r.iterations, opt.itd.max_iterations)];
    const RayView v1{views.R[im1], views.t[im1], r.ray1};
    const RayView v2{views.R[im2], views.t[im2], r.ray2};
    return triangulate_two_rays(v1, v2, X);
  }

  // Two-view hypothesis from observations (i, j); false if the solver fails.
  bool hypothesis(int im1, const Eigen::Vector2d& x1, int im2, const Eigen::Vector2d& x2,
                  Eigen::Vector3d* X) {
    const Camera& c1 = views.camera(im1);
    const Camera& c2 = views.camera(im2);
    RayView v1{views.R[im1], views.t[im1], Eigen::Vector3d::Zero()};
    RayView v2{views.R[im2], views.t[im2], Eigen::Vector3d::Zero()};
    switch (opt.method) {
      case TriangulationMethod::kITD:
        return itd_point(itd_cameras(c1, c2, views.essential(im1, im2), x1, x2, opt.itd,
                                     opt.force_generic_itd),
                         im1, im2, X);
      case TriangulationMethod::kLindstrom:
        if (!lindstrom_cameras(c1, c2, views.essential(im1, im2), x1, x2, &v1.ray, &v2.ray))
          return false;
        return triangulate_two_rays(v1, v2, X);
      case TriangulationMethod::kDLT: {
        Eigen::Vector2d uv1, uv2;
        if (!cam_from_img_uv(c1, x1, &uv1) || !cam_from_img_uv(c2, x2, &uv2)) return false;
        v1.ray << uv1, 1.0;
        v2.ray << uv2, 1.0;
        const RayView vs[2] = {v1, v2};
        return triangulate_dlt(vs, 2, X);
      }
    }
    return false;
  }

  // All pairs for short tracks; for long ones a seeded sample of distinct pairs, drawn lazily
  // (more_pairs) so that the common early stop costs only the pairs it uses, each pair's second
  // view the farthest (camera centre) of 3 random candidates: long tracks of slowly moving cameras
  // (video) have many pairs below the triangulation-angle threshold, and wide baselines are the
  // useful ones. At most 3 * max_pairs pairs are drawn (the caller stops at max_pairs valid ones).
  void pick_pairs(int n, uint64_t track_seed) {
    pairs.clear();
    const int64_t all = static_cast<int64_t>(n) * (n - 1) / 2;
    sample_left = 0;
    if (all <= opt.max_pairs) {
      for (int i = 0; i < n; ++i)
        for (int j = i + 1; j < n; ++j) pairs.emplace_back(i, j);
      return;
    }
    rng = SplitMix64(track_seed);
    sample_left = std::min<int64_t>(3 * static_cast<int64_t>(opt.max_pairs), all);
  }

  // Appends up to k sampled pairs (see pick_pairs); false when the sample is exhausted.
  bool more_pairs(const int32_t* img, int n, int k) {
    bool added = false;
    for (int tries = 0; k > 0 && sample_left > 0 && tries < 8 * k; ++tries) {
      const int i0 = static_cast<int>(rng.uniform_int(n));
      const Eigen::Vector3d Ci = views.center(img[i0]);
      int j0 = -1;
      double best = -1.0;
      for (int c = 0; c < 3; ++c) {
        int j = static_cast<int>(rng.uniform_int(n - 1));
        if (j >= i0) ++j;
        const double d = (views.center(img[j]) - Ci).squaredNorm();
        if (d > best) best = d, j0 = j;
      }
      const std::pair<int, int> pr(std::min(i0, j0), std::max(i0, j0));
      if (std::find(pairs.begin(), pairs.end(), pr) != pairs.end()) continue;
      pairs.push_back(pr);
      --sample_left, --k;
      added = true;
    }
    return added;
  }

  void errors(const int32_t* img, const Eigen::Vector2d* xy, int n, const Eigen::Vector3d& X,
              std::vector<double>* e) {
    e->resize(n);
    for (int i = 0; i < n; ++i) (*e)[i] = views.reprojection_error(img[i], X, xy[i]);
  }

  // True if some pair of inliers (distinct images) sees X under an angle >= the minimum.
  // Early exit, and no acos: the test is on the cosine (angle_below).
  bool spans_min_angle(const int32_t* img, int n, const std::vector<double>& e,
                       const Eigen::Vector3d& X, double cos_min) {
    const double thr = opt.max_error_px;
    for (int i = 0; i < n; ++i) {
      if (!(e[i] < thr)) continue;
      const Eigen::Vector3d Ci = views.center(img[i]);
      for (int j = i + 1; j < n; ++j) {
        if (!(e[j] < thr) || img[i] == img[j]) continue;
        if (!angle_below(X, Ci, views.center(img[j]), cos_min)) return true;
      }
    }
    return false;
  }

  // LM on the inliers of *e (e_k < max_error), inliers re-selected and re-refined until the set
  // is stable (at most 3 rounds); updates X and e. False if a refinement fails.
  bool refine_inliers(const int32_t* img, const Eigen::Vector2d* xy, int n,
                      const PointRefinementOptions& ropt, Eigen::Vector3d* X,
                      std::vector<double>* e) {
    const double thr = opt.max_error_px;
    for (int round = 0; round < 3; ++round) {
      in_image.clear();
      in_xy.clear();
      for (int k = 0; k < n; ++k)
        if ((*e)[k] < thr) in_image.push_back(img[k]), in_xy.push_back(xy[k]);
      if (in_image.size() < 2) return true;
      Eigen::Vector3d Xr = *X;
      if (!refine_point(views, in_image.data(), in_xy.data(), static_cast<int>(in_image.size()),
                        ropt, &Xr))
        return false;
      errors(img, xy, n, Xr, &err);
      bool same = true;
      for (int k = 0; k < n; ++k) same &= (err[k] < thr) == ((*e)[k] < thr);
      *X = Xr;
      e->swap(err);
      if (same) break;
    }
    return true;
  }

  TrackStatus run(int64_t track, const int32_t* img, const Eigen::Vector2d* xy, int n,
                  Eigen::Vector3d* X_out, uint8_t* inlier, double* error_out) {
    const double thr = opt.max_error_px, thr2 = thr * thr;
    for (int i = 0; i < n; ++i) inlier[i] = 0, error_out[i] = kInf;
    *X_out = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
    if (n < 2) return TrackStatus::kTooShort;
    pick_pairs(n, mix_seed(opt.seed, static_cast<uint64_t>(track)));
    const double cos_min_angle = std::cos(opt.min_tri_angle_deg * M_PI / 180.0);
    auto msac = [&](const std::vector<double>& ev) {
      double score = 0.0;
      for (int k = 0; k < n; ++k) score += std::min(ev[k] * ev[k], thr2);
      return score;
    };
    auto count_inliers = [&](const std::vector<double>& ev) {
      int c = 0;
      for (int k = 0; k < n; ++k) c += ev[k] < thr;
      return c;
    };
    hyps.clear();
    // Long tracks (sampled pairs) stop adaptively, as RANSAC does: once the best hypothesis so far
    // has w = inliers / n, N = log(1 - confidence) / log(1 - w^2) pairs suffice.
    const bool sampled = static_cast<int64_t>(n) * (n - 1) / 2 > opt.max_pairs;
    int best_unrefined_inliers = 0, drawn = 0, angle_rejected = 0;
    // ITD hypotheses are solved kGroup pairs at a time (lock-step lanes, itd_cameras_many); the
    // other methods one by one. The adaptive stop is checked before each pair as usual.
    constexpr int kGroup = 4;
    const bool grouped = opt.method == TriangulationMethod::kITD;
    for (size_t g = 0;; g += grouped ? kGroup : 1) {
      if (g + kGroup > pairs.size() && sampled) more_pairs(img, n, 2 * kGroup);
      if (g >= pairs.size()) break;
      const int gm = grouped ? static_cast<int>(std::min<size_t>(kGroup, pairs.size() - g)) : 1;
      bool solved[kGroup] = {false, false, false, false};
      Eigen::Vector3d Xg[kGroup];
      if (grouped) {
        ITDPair todo[kGroup];
        Eigen::Matrix3d E[kGroup];
        int slot[kGroup], nt = 0;
        for (int q = 0; q < gm; ++q) {
          const auto [i, j] = pairs[g + q];
          if (img[i] == img[j]) continue;
          E[nt] = views.essential(img[i], img[j]);
          todo[nt] = ITDPair{&views.camera(img[i]), &views.camera(img[j]), &E[nt], xy[i], xy[j],
                             opt.force_generic_itd};
          slot[nt++] = q;
        }
        ITDResult res[kGroup];
        itd_cameras_many(todo, nt, opt.itd, res);
        for (int t = 0; t < nt; ++t) {
          const auto [i, j] = pairs[g + slot[t]];
          solved[slot[t]] = itd_point(res[t], img[i], img[j], &Xg[slot[t]]);
        }
      }
      for (int q = 0; q < gm; ++q) {
        const auto [i, j] = pairs[g + q];
        if (sampled && static_cast<int>(hyps.size()) >= opt.max_pairs) {
          g = pairs.size();  // enough valid hypotheses
          break;
        }
        if (sampled && drawn >= opt.min_pairs && best_unrefined_inliers > 0) {
          const double w = static_cast<double>(best_unrefined_inliers) / n;
          const double miss = 1.0 - w * w;
          if (miss <= 0.0 || drawn >= std::log(1.0 - opt.confidence) / std::log(miss)) {
            g = pairs.size();  // stop the outer loop too
            break;
          }
        }
        ++drawn;
        if (img[i] == img[j]) continue;
        Eigen::Vector3d X;
        ++stats.hypotheses;
        if (grouped) {
          if (!solved[q]) continue;
          X = Xg[q];
        } else if (!hypothesis(img[i], xy[i], img[j], xy[j], &X)) {
          continue;
        }
        if (!in_front(views, img[i], X) || !in_front(views, img[j], X)) {
          ++stats.rejected_cheirality;
          continue;
        }
        if (angle_below(X, views.center(img[i]), views.center(img[j]), cos_min_angle)) {
          ++stats.rejected_angle;
          ++angle_rejected;
          continue;
        }
        errors(img, xy, n, X, &err);
        hyps.push_back({msac(err), X});
        best_unrefined_inliers = std::max(best_unrefined_inliers, count_inliers(err));
      }
      if (g >= pairs.size()) break;
    }
    if (hyps.empty())  // every solvable pair below the angle threshold: report it as such
      return angle_rejected > 0 ? TrackStatus::kSmallAngle : TrackStatus::kNoValidPair;
    // Local optimisation (LO-RANSAC): the best few hypotheses are refined on their inliers and
    // re-scored, since a two-view point's errors on the other views are not yet representative.
    const int n_lo = opt.refine ? std::min<int>(opt.lo_candidates, hyps.size()) : 1;
    std::partial_sort(hyps.begin(), hyps.begin() + n_lo, hyps.end(),
                      [](const Hypothesis& a, const Hypothesis& b) { return a.score < b.score; });
    double best_score = kInf;
    int best_inliers = 0;
    Eigen::Vector3d X;
    std::vector<double>& e = best_err;
    bool any = false, refine_failed = false;
    seen_sets.clear();
    PointRefinementOptions lo_refinement = opt.refinement;
    lo_refinement.max_iterations = std::min(opt.refinement.max_iterations, opt.lo_iterations);
    for (int h = 0; h < n_lo; ++h) {
      // With every observation an inlier nothing can beat the current best on inliers, and its
      // MSAC tie-break would refine the same set to the same optimum.
      if (opt.prefer_inliers && best_inliers == n) break;
      Eigen::Vector3d Xh = hyps[h].X;
      errors(img, xy, n, Xh, &cand_err);
      if (count_inliers(cand_err) < 2) continue;
      // Hypotheses with the same inlier set refine to the same point: refine each set once.
      uint64_t set_hash = 1469598103934665603ULL;
      for (int k = 0; k < n; ++k)
        if (cand_err[k] < thr)
          set_hash = (set_hash ^ static_cast<uint64_t>(k + 1)) * 1099511628211ULL;
      if (std::find(seen_sets.begin(), seen_sets.end(), set_hash) != seen_sets.end()) continue;
      seen_sets.push_back(set_hash);
      if (opt.refine && !refine_inliers(img, xy, n, lo_refinement, &Xh, &cand_err)) {
        refine_failed = true;
        continue;
      }
      const int inl = count_inliers(cand_err);
      if (inl < 2) continue;

      const double score = msac(cand_err);
      const bool better = opt.prefer_inliers
                              ? (inl > best_inliers || (inl == best_inliers && score < best_score))
                              : (score < best_score || (score == best_score && inl > best_inliers));
      if (better) {
        best_score = score;
        best_inliers = inl;
        X = Xh;
        e = cand_err;
        any = true;
      }
    }
    if (!any) return refine_failed ? TrackStatus::kRefineFailed : TrackStatus::kTooFewInliers;
    // The winner of the (short) local optimisation is refined to convergence.
    if (opt.refine && n_lo > 1) {
      Eigen::Vector3d Xf = X;
      cand_err = e;
      if (refine_inliers(img, xy, n, opt.refinement, &Xf, &cand_err) &&
          count_inliers(cand_err) >= 2) {
        X = Xf;
        e = cand_err;
      }
    }
    if (!spans_min_angle(img, n, e, X, cos_min_angle)) return TrackStatus::kSmallAngle;
    *X_out = X;
    for (int k = 0; k < n; ++k) {
      inlier[k] = e[k] < thr;
      error_out[k] = e[k];
    }
    return TrackStatus::kOk;
  }
};

void merge(TrackTriangulationStats* into, const TrackTriangulationStats& s) {
  if (into->itd_iteration_histogram.size() < s.itd_iteration_histogram.size())
    into->itd_iteration_histogram.resize(s.itd_iteration_histogram.size(), 0);
  for (size_t k = 0; k < s.itd_iteration_histogram.size(); ++k)
    into->itd_iteration_histogram[k] += s.itd_iteration_histogram[k];
  into->itd_calls += s.itd_calls;
  into->itd_not_converged += s.itd_not_converged;
  into->itd_failed += s.itd_failed;
  into->hypotheses += s.hypotheses;
  into->rejected_cheirality += s.rejected_cheirality;
  into->rejected_angle += s.rejected_angle;
}

}  // namespace

TrackTriangulationStats triangulate_tracks(const ViewSet& views, const TrackSet& tracks,
                                           int64_t begin, int64_t end,
                                           const TrackTriangulationOptions& options,
                                           const TrackTriangulationOutput& out) {
  options.check();
  TrackTriangulationStats total;
  total.itd_iteration_histogram.assign(options.itd.max_iterations + 1, 0);
  std::mutex mutex;
  const auto* xy_all = reinterpret_cast<const Eigen::Vector2d*>(tracks.obs_xy);
  parallel_for(end - begin, options.num_threads, 256, [&](int64_t b, int64_t e) {
    Worker w(views, options);
    for (int64_t k = begin + b; k < begin + e; ++k) {
      const int64_t o0 = tracks.offsets[k], o1 = tracks.offsets[k + 1];
      Eigen::Vector3d X;
      const TrackStatus st = w.run(k, tracks.obs_image + o0, xy_all + o0, static_cast<int>(o1 - o0),
                                   &X, out.inlier + o0, out.error + o0);
      out.status[k] = static_cast<int8_t>(st);
      for (int c = 0; c < 3; ++c) out.xyz[3 * k + c] = X(c);
    }
    std::lock_guard<std::mutex> lock(mutex);
    merge(&total, w.stats);
  });
  return total;
}

void track_reprojection_errors(const ViewSet& views, const TrackSet& tracks, const double* xyz,
                               int num_threads, double* errors) {
  const auto* xy_all = reinterpret_cast<const Eigen::Vector2d*>(tracks.obs_xy);
  parallel_for(tracks.num_tracks, num_threads, 1024, [&](int64_t b, int64_t e) {
    for (int64_t k = b; k < e; ++k) {
      const Eigen::Vector3d X(xyz[3 * k], xyz[3 * k + 1], xyz[3 * k + 2]);
      for (int64_t o = tracks.offsets[k]; o < tracks.offsets[k + 1]; ++o)
        errors[o] = X.allFinite() ? views.reprojection_error(tracks.obs_image[o], X, xy_all[o])
                                  : std::numeric_limits<double>::quiet_NaN();
    }
  });
}

}  // namespace radsfm
