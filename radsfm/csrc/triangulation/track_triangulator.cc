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
// grow_inlier_set tries a final point with exactly this many near misses at most (see there).
constexpr int kMaxNearMisses = 1;

// True if the angle at X between the rays to C1 and C2 is below acos(cos_min) (no acos needed).
bool angle_below(const Eigen::Vector3d& X, const Eigen::Vector3d& C1, const Eigen::Vector3d& C2,
                 double cos_min) {
  const Eigen::Vector3d a = X - C1, b = X - C2;
  const double d = a.dot(b);
  const double nn = a.squaredNorm() * b.squaredNorm();
  // cos = d / sqrt(nn) > cos_min  <=>  (d > 0 and d^2 > cos_min^2 nn) for cos_min >= 0.
  return !(nn > 0.0) || (d > 0.0 && d * d > cos_min * cos_min * nn);
}

bool in_front(const ViewKernel& v, const Eigen::Vector3d& X) {
  return (v.R * X + v.t)(2) > kMinDepth;
}

// Worker state: scratch buffers reused across tracks, and per-thread statistics.
struct Worker {
  const ViewSet& views;
  const ViewKernel* kv;  // views.kernels(): poses, centres, projectors resolved once
  const TrackTriangulationOptions& opt;
  TrackTriangulationStats stats;
  std::vector<std::pair<int, int>> pairs, sorted_pairs;
  std::vector<double> baseline;
  std::vector<int> pair_order;
  std::vector<uint64_t> seen_sets;
  SplitMix64 rng{0};
  int64_t sample_left = 0;
  std::vector<double> err, best_err, cand_err, grown_err;
  std::vector<int> in_image;
  std::vector<Eigen::Vector2d> in_xy;

  Worker(const ViewSet& v, const ViewKernel* k, const TrackTriangulationOptions& o)
      : views(v), kv(k), opt(o) {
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

  // Short tracks: every pair, widest baseline (camera centres farthest apart) first, so that
  // the adaptive stop usually ends the search on a well-conditioned pair. Ties keep index order.
  void order_by_baseline(const int32_t* img) {
    baseline.resize(pairs.size());
    for (size_t k = 0; k < pairs.size(); ++k)
      baseline[k] =
          (kv[img[pairs[k].first]].center - kv[img[pairs[k].second]].center).squaredNorm();
    pair_order.resize(pairs.size());
    for (size_t k = 0; k < pairs.size(); ++k) pair_order[k] = static_cast<int>(k);
    std::stable_sort(pair_order.begin(), pair_order.end(),
                     [&](int a, int b) { return baseline[a] > baseline[b]; });
    sorted_pairs.resize(pairs.size());
    for (size_t k = 0; k < pairs.size(); ++k) sorted_pairs[k] = pairs[pair_order[k]];
    pairs.swap(sorted_pairs);
  }

  // All pairs for short tracks; for long ones a seeded sample of distinct pairs, drawn lazily
  // (more_pairs) so that the common early stop costs only the pairs it uses, each pair's second
  // view the farthest (camera centre) of 3 random candidates: long tracks of slowly moving cameras
  // (video) have many pairs below the triangulation-angle threshold, and wide baselines are the
  // useful ones. At most 3 * max_pairs pairs are drawn (the caller stops at max_pairs valid ones).
  void pick_pairs(int n, uint64_t track_seed, const int32_t* img) {
    pairs.clear();
    const int64_t all = static_cast<int64_t>(n) * (n - 1) / 2;
    sample_left = 0;
    if (all <= opt.max_pairs) {
      for (int i = 0; i < n; ++i)
        for (int j = i + 1; j < n; ++j) pairs.emplace_back(i, j);
      order_by_baseline(img);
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
      const Eigen::Vector3d& Ci = kv[img[i0]].center;
      int j0 = -1;
      double best = -1.0;
      for (int c = 0; c < 3; ++c) {
        int j = static_cast<int>(rng.uniform_int(n - 1));
        if (j >= i0) ++j;
        const double d = (kv[img[j]].center - Ci).squaredNorm();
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

  // FNV-1a hash of the indices of the inliers (e_k < max_error): the identity of an inlier set.
  uint64_t inlier_set_hash(const std::vector<double>& e, int n) const {
    uint64_t h = 1469598103934665603ULL;
    for (int k = 0; k < n; ++k)
      if (e[k] < opt.max_error_px) h = (h ^ static_cast<uint64_t>(k + 1)) * 1099511628211ULL;
    return h;
  }

  void errors(const int32_t* img, const Eigen::Vector2d* xy, int n, const Eigen::Vector3d& X,
              std::vector<double>* e) {
    e->resize(n);
    for (int i = 0; i < n; ++i) (*e)[i] = kv[img[i]].reprojection_error(X, xy[i]);
  }

  // True if some pair of inliers (distinct images) sees X under an angle >= the minimum.
  // Early exit, and no acos: the test is on the cosine (angle_below).
  bool spans_min_angle(const int32_t* img, int n, const std::vector<double>& e,
                       const Eigen::Vector3d& X, double cos_min) {
    const double thr = opt.max_error_px;
    for (int i = 0; i < n; ++i) {
      if (!(e[i] < thr)) continue;
      const Eigen::Vector3d& Ci = kv[img[i]].center;
      for (int j = i + 1; j < n; ++j) {
        if (!(e[j] < thr) || img[i] == img[j]) continue;
        if (!angle_below(X, Ci, kv[img[j]].center, cos_min)) return true;
      }
    }
    return false;
  }

  // LM on the inliers of *e (e_k < max_error), inliers re-selected and re-refined until the set
  // is stable (at most 3 rounds); updates X and e. False if a refinement fails. *converged: the
  // last LM stopped by its tolerances (not its iteration limit) and the inlier set is stable, so
  // refining again from X would not move it. *stable: the inlier set of the returned errors is
  // the one the last LM ran on.
  bool refine_inliers(const int32_t* img, const Eigen::Vector2d* xy, int n,
                      const PointRefinementOptions& ropt, Eigen::Vector3d* X,
                      std::vector<double>* e, bool* converged = nullptr, bool* stable = nullptr) {
    const double thr = opt.max_error_px;
    if (converged) *converged = false;
    if (stable) *stable = false;
    for (int round = 0; round < 3; ++round) {
      in_image.clear();
      in_xy.clear();
      for (int k = 0; k < n; ++k)
        if ((*e)[k] < thr) in_image.push_back(img[k]), in_xy.push_back(xy[k]);
      if (in_image.size() < 2) return true;
      Eigen::Vector3d Xr = *X;
      PointRefinementSummary summary;
      ++stats.lm_runs;
      const bool ok = refine_point(kv, in_image.data(), in_xy.data(),
                                   static_cast<int>(in_image.size()), ropt, &Xr, &summary);
      stats.lm_evaluations += summary.evaluations;
      if (!ok) return false;
      errors(img, xy, n, Xr, &err);
      bool same = true;
      for (int k = 0; k < n; ++k) same &= (err[k] < thr) == ((*e)[k] < thr);
      *X = Xr;
      e->swap(err);
      if (same) {
        if (converged) *converged = summary.converged;
        if (stable) *stable = true;
        break;
      }
    }
    return true;
  }

  // Inlier sets near the threshold can be bistable: the optimum on S leaves an observation o
  // just above max_error, while the optimum on S + {o} has every error of S + {o} below it (the
  // point moves towards o). Which of the two LO-RANSAC ends on depends on the pairs drawn; COLMAP's
  // exhaustive sampling of short tracks finds the larger one. So a final point with a single near
  // miss (max_error <= e < 2 max_error) is also refined on its inliers plus that observation,
  // inliers re-selected until stable, and replaced only if better by both measures: more inliers
  // and a lower MSAC (truncated) cost, or, without prefer_inliers, a lower MSAC cost. A larger
  // set whose extra observation, pulled inside the threshold, costs the others more than it gains
  // is not a better robust fit: on a real model with noisy matches (BAL Trafalgar) accepting it on
  // the inlier count alone kept 0.8% more observations and raised the median error by 3%. Several
  // near misses are the signature of a camera whose model is off towards the border (5% distortion
  // error: a dozen per long track), not of one observation on the fence; refining with all of them
  // cost a third more LM work there and hardly ever gained, so those tracks are left as they are.
  void grow_inlier_set(const int32_t* img, const Eigen::Vector2d* xy, int n, Eigen::Vector3d* X,
                       std::vector<double>* e) {
    const double thr = opt.max_error_px;
    grown_err = *e;
    int near = 0;
    for (int k = 0; k < n; ++k)
      if (grown_err[k] >= thr && grown_err[k] < 2.0 * thr) grown_err[k] = 0.0, ++near;
    if (near == 0 || near > kMaxNearMisses) return;
    Eigen::Vector3d Xg = *X;
    if (!refine_inliers(img, xy, n, opt.refinement, &Xg, &grown_err)) return;
    int inl = 0, inl0 = 0;
    double sc = 0.0, sc0 = 0.0;
    for (int k = 0; k < n; ++k) {
      inl += grown_err[k] < thr, inl0 += (*e)[k] < thr;
      sc += std::min(grown_err[k] * grown_err[k], thr * thr);
      sc0 += std::min((*e)[k] * (*e)[k], thr * thr);
    }
    const bool better = sc < sc0 && (!opt.prefer_inliers || inl > inl0);
    if (!better) return;
    *X = Xg;
    e->swap(grown_err);
  }

  // Errors of X on every observation and their MSAC score; stops early (returns false) once X
  // cannot beat the best hypothesis (best_inliers, best_msac): with prefer_inliers once more than
  // n - best_inliers observations are outliers (fewer inliers), or exactly that many while the
  // partial MSAC sum already reaches best_msac (a tie on inliers loses on MSAC: the terms are >= 0,
  // so the partial sum bounds the final one from below); by MSAC alone once the partial sum reaches
  // best_msac. A hypothesis stopped early could never become the best, so the result is the same.
  bool score(const int32_t* img, const Eigen::Vector2d* xy, int n, const Eigen::Vector3d& X,
             int best_inliers, double best_msac, std::vector<double>* e, int* inliers,
             double* msac) {
    const double thr = opt.max_error_px, thr2 = thr * thr;
    const int max_outliers = opt.prefer_inliers ? n - best_inliers : n;
    e->resize(n);
    double* ev = e->data();
    int out = 0;
    double sum = 0.0;
    for (int k = 0; k < n; ++k) {
      const double v = kv[img[k]].reprojection_error(X, xy[k]);
      ev[k] = v;
      if (v < thr) {
        sum += v * v;
      } else {
        sum += thr2;
        if (++out > max_outliers) return false;
      }
      if (sum >= best_msac && (!opt.prefer_inliers || out == max_outliers)) return false;
    }
    *inliers = n - out;
    *msac = sum;
    return true;
  }

  // LO-RANSAC per track. Pair hypotheses (see pick_pairs) are drawn in order; each valid one (in
  // front of both views, triangulation angle >= the minimum) is scored on all observations
  // (MSAC, early exit); a new best hypothesis (more inliers, then lower MSAC) is locally
  // optimised (LM on its inliers, lo_iterations steps, inliers re-selected), once per inlier
  // set, and the refined point replaces the best refined one if it is better (prefer_inliers:
  // inliers, then MSAC; else MSAC). The search stops as RANSAC does, for short and long tracks
  // alike: after N = log(1 - confidence) / log(1 - w^2) pairs for the best inlier ratio w
  // (N = 0 when every observation is an inlier: the first pair that explains the whole track
  // ends it), at least min_pairs pairs for long (sampled) tracks; the winner is then refined once
  // to convergence.
  TrackStatus run(int64_t track, const int32_t* img, const Eigen::Vector2d* xy, int n,
                  Eigen::Vector3d* X_out, uint8_t* inlier, double* error_out) {
    const double thr = opt.max_error_px;
    for (int i = 0; i < n; ++i) inlier[i] = 0, error_out[i] = kInf;
    *X_out = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
    if (n < 2) return TrackStatus::kTooShort;
    pick_pairs(n, mix_seed(opt.seed, static_cast<uint64_t>(track)), img);
    const double cos_min_angle = std::cos(opt.min_tri_angle_deg * M_PI / 180.0);
    auto count_inliers = [&](const std::vector<double>& ev) {
      int c = 0;
      for (int k = 0; k < n; ++k) c += ev[k] < thr;
      return c;
    };
    auto msac_of = [&](const std::vector<double>& ev) {
      double sc = 0.0;
      for (int k = 0; k < n; ++k) sc += std::min(ev[k] * ev[k], thr * thr);
      return sc;
    };
    const bool sampled = static_cast<int64_t>(n) * (n - 1) / 2 > opt.max_pairs;
    const double log_fail = std::log(1.0 - opt.confidence);
    // pairs needed for inlier ratio w (RANSAC's bound for a 2-point sample)
    auto needed = [&](int inl) -> double {
      const double w = static_cast<double>(inl) / n;
      const double miss = 1.0 - w * w;
      return miss <= 0.0 ? 0.0 : log_fail / std::log(miss);
    };
    const int min_drawn = sampled ? opt.min_pairs : 1;
    int hyp_inliers = 0;  // best unrefined hypothesis
    double hyp_score = kInf;
    int best_inliers = 0;  // best refined (or, without refine, unrefined) point
    double best_score = kInf;
    Eigen::Vector3d X_best;
    std::vector<double>& e_best = best_err;
    bool any = false, refine_failed = false, best_converged = false;
    int drawn = 0, valid = 0, angle_rejected = 0, lo_done = 0;
    seen_sets.clear();
    PointRefinementOptions lo_refinement = opt.refinement;
    lo_refinement.max_iterations = std::min(opt.refinement.max_iterations, opt.lo_iterations);
    // The stopping rule, checked before every hypothesis and before solving a group (a group
    // solved past the stop would be wasted: lanes are independent, so the group sizes do not
    // change any result).
    //
    // With refinement, a refined best on which every observation is an inlier ends the search at
    // once, min_pairs or not: no hypothesis can have more inliers, and one with as many has the
    // same inlier set, whose refinement is the same optimum (its local optimisation would even be
    // skipped as a repeated set), so the remaining pairs could not change the result.
    auto done = [&]() {
      if (opt.refine && any && best_inliers == n) return true;
      const int best_w = std::max(hyp_inliers, best_inliers);
      return (sampled && valid >= opt.max_pairs) ||
             (any && drawn >= min_drawn && drawn >= needed(best_w));
    };
    // ITD hypotheses are solved in lock-step groups (itd_cameras_many): the first pair alone
    // (it often ends the search), then as many as the stopping rule still asks for, at most kGroup
    // at a time; the other methods one by one.
    constexpr int kGroup = 4;
    const bool grouped = opt.method == TriangulationMethod::kITD;
    bool stop = false;
    for (size_t g = 0; !stop;) {
      if (done()) break;
      if (sampled && g + kGroup > pairs.size()) more_pairs(img, n, 2 * kGroup);
      if (g >= pairs.size()) break;
      int want = 1;
      if (grouped && g > 0) {
        double rest = kGroup;  // pairs the stopping rule still needs (all, before a valid best)
        if (any)
          rest = std::max<double>(min_drawn, needed(std::max(hyp_inliers, best_inliers))) - drawn;
        want = static_cast<int>(std::clamp(std::ceil(rest), 1.0, static_cast<double>(kGroup)));
      }
      const int gm = static_cast<int>(std::min<size_t>(want, pairs.size() - g));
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
        if (done()) {
          stop = true;
          break;
        }
        const auto [i, j] = pairs[g + q];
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
        if (!in_front(kv[img[i]], X) || !in_front(kv[img[j]], X)) {
          ++stats.rejected_cheirality;
          continue;
        }
        if (angle_below(X, kv[img[i]].center, kv[img[j]].center, cos_min_angle)) {
          ++stats.rejected_angle;
          ++angle_rejected;
          continue;
        }
        ++valid;
        int inl = 0;
        double sc = 0.0;
        ++stats.scored;
        if (!score(img, xy, n, X, hyp_inliers, hyp_score, &err, &inl, &sc)) continue;
        const bool new_best = opt.prefer_inliers
                                  ? (inl > hyp_inliers || (inl == hyp_inliers && sc < hyp_score))
                                  : sc < hyp_score;
        if (!new_best || inl < 2) continue;
        hyp_inliers = inl;
        hyp_score = sc;
        // Local optimisation of the new best, once per inlier set.
        Eigen::Vector3d Xh = X;
        cand_err = err;
        bool cand_converged = false;
        if (opt.refine) {
          const uint64_t set_hash = inlier_set_hash(cand_err, n);
          if (std::find(seen_sets.begin(), seen_sets.end(), set_hash) != seen_sets.end()) continue;
          if (lo_done >= opt.lo_candidates) continue;  // LO budget
          seen_sets.push_back(set_hash);
          ++lo_done;
          ++stats.lo_runs;
          bool settled = false;
          if (!refine_inliers(img, xy, n, lo_refinement, &Xh, &cand_err, &cand_converged,
                              &settled)) {
            refine_failed = true;
            continue;
          }
          // The set the refinement settled on (stable: its last LM ran on it) is seen too: a
          // later hypothesis with exactly these inliers would refine the same set again.
          if (settled) {
            const uint64_t result_hash = inlier_set_hash(cand_err, n);
            if (std::find(seen_sets.begin(), seen_sets.end(), result_hash) == seen_sets.end())
              seen_sets.push_back(result_hash);
          }
          inl = count_inliers(cand_err);
          if (inl < 2) continue;
          sc = msac_of(cand_err);
        }
        const bool better = opt.prefer_inliers
                                ? (inl > best_inliers || (inl == best_inliers && sc < best_score))
                                : (sc < best_score || (sc == best_score && inl > best_inliers));
        if (better) {
          best_score = sc;
          best_inliers = inl;
          X_best = Xh;
          e_best = cand_err;
          best_converged = cand_converged;
          any = true;
        }
      }
      g += gm;
    }
    if (!any) {
      if (valid == 0)  // every solvable pair below the angle threshold: report it as such
        return angle_rejected > 0 ? TrackStatus::kSmallAngle : TrackStatus::kNoValidPair;
      return refine_failed ? TrackStatus::kRefineFailed : TrackStatus::kTooFewInliers;
    }
    // The winner of the (short) local optimisation is refined once, to convergence, unless its
    // local optimisation already converged (within lo_iterations, on a stable inlier set): the
    // same LM from the same point would stop at once.
    if (opt.refine && !best_converged) {
      ++stats.final_refinements;
      Eigen::Vector3d Xf = X_best;
      cand_err = e_best;
      if (refine_inliers(img, xy, n, opt.refinement, &Xf, &cand_err) &&
          count_inliers(cand_err) >= 2) {
        X_best = Xf;
        e_best = cand_err;
      }
    }
    if (opt.refine) grow_inlier_set(img, xy, n, &X_best, &e_best);
    if (!spans_min_angle(img, n, e_best, X_best, cos_min_angle)) return TrackStatus::kSmallAngle;
    *X_out = X_best;
    for (int k = 0; k < n; ++k) {
      inlier[k] = e_best[k] < thr;
      error_out[k] = e_best[k];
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
  into->scored += s.scored;
  into->lo_runs += s.lo_runs;
  into->final_refinements += s.final_refinements;
  into->lm_runs += s.lm_runs;
  into->lm_evaluations += s.lm_evaluations;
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
  const std::vector<ViewKernel> kernels = views.kernels();
  const int64_t obs0 = tracks.offsets[begin];
  // Small chunks taken from a shared counter keep both cores busy to the end of the range however
  // long and short tracks are mixed (a chunk of 64 tracks is a few ms at most).
  parallel_for(end - begin, options.num_threads, 64, [&](int64_t b, int64_t e) {
    Worker w(views, kernels.data(), options);
    for (int64_t k = begin + b; k < begin + e; ++k) {
      const int64_t o0 = tracks.offsets[k], o1 = tracks.offsets[k + 1];
      Eigen::Vector3d X;
      const TrackStatus st = w.run(k, tracks.obs_image + o0, xy_all + o0, static_cast<int>(o1 - o0),
                                   &X, out.inlier + (o0 - obs0), out.error + (o0 - obs0));
      out.status[k - begin] = static_cast<int8_t>(st);
      for (int c = 0; c < 3; ++c) out.xyz[3 * (k - begin) + c] = X(c);
    }
    std::lock_guard<std::mutex> lock(mutex);
    merge(&total, w.stats);
  });
  return total;
}

void track_reprojection_errors(const ViewSet& views, const TrackSet& tracks, const double* xyz,
                               int num_threads, double* errors) {
  const auto* xy_all = reinterpret_cast<const Eigen::Vector2d*>(tracks.obs_xy);
  const std::vector<ViewKernel> kv = views.kernels();
  parallel_for(tracks.num_tracks, num_threads, 1024, [&](int64_t b, int64_t e) {
    for (int64_t k = b; k < e; ++k) {
      const Eigen::Vector3d X(xyz[3 * k], xyz[3 * k + 1], xyz[3 * k + 2]);
      for (int64_t o = tracks.offsets[k]; o < tracks.offsets[k + 1]; ++o)
        errors[o] = X.allFinite() ? kv[tracks.obs_image[o]].reprojection_error(X, xy_all[o])
                                  : std::numeric_limits<double>::quiet_NaN();
    }
  });
}

}  // namespace radsfm
