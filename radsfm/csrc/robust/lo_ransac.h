// Generic LO-RANSAC with MSAC scoring (Chum, Matas, Kittler 2003; Lebeda, Matas, Chum, "Fixing the
// Locally Optimized RANSAC", BMVC 2012), header-only, PoseLib-style duck-typed estimator:
//
//   struct Estimator {
//     using Model = ...;                        // copyable
//     int sample_size() const;                  // minimal sample size s
//     int num_data() const;                     // N
//     // Models from the data indexed by `sample` (size s); append to *models (cleared by caller).
//     void generate_models(const std::vector<int>& sample, std::vector<Model>* models);
//     // MSAC score sum_i min(e_i^2, thr^2) (lower is better) and the number of inliers e_i < thr.
//     // May stop early and return any value > best_score_so_far once the partial sum exceeds it.
//     double score_model(const Model& m, double thr, double best_score_so_far, int* num_inliers);
//     // Indices i with e_i < thr.
//     void inliers(const Model& m, double thr, std::vector<int>* indices);
//     // Local optimisation from the inliers (e.g. non-minimal fit + nonlinear refinement),
//     // starting at *model; may leave *model unchanged.
//     void refine_model(const std::vector<int>& inlier_indices, Model* model);
//
//     // Optional (preemptive verification, detected at compile time):
//     // Number of inliers e_i < thr among the indices `subset`.
//     int count_inliers(const Model& m, double thr, const std::vector<int>& subset) const;
//     // Called before each generate_models: models (or their partial stages, e.g. a 1D radial
//     // pose before its upgrade) with fewer than min_inliers inliers on `subset` may be dropped.
//     void set_preemption(const std::vector<int>& subset, int min_inliers, double thr);
//   };
//
// Loop: draw s distinct indices uniformly (own SplitMix64 stream from `seed`, so runs are
// reproducible and independent of other RNG users), generate models, score each; on every new best
// model, if `lo`, run local optimisation: inliers of the best -> refine_model -> rescore, repeated
// while the score strictly improves and the inlier set changes (at most lo_max_rounds). LO is
// bounded: it refines on at most lo_max_points inliers (an evenly strided subset of the inlier
// list, so deterministic), runs at most lo_max_runs times, and never twice from the same inlier
// set. After the loop, if `final_refinement`, one more such local optimisation on the best model,
// on all its inliers.
//
// Preemptive verification (Matas & Chum, "Randomized RANSAC with T(d,d) test", BMVC 2002; here a
// binomial bail-out test in the spirit of their SPRT): a fixed random subset of
// m = preemptive_points indices is drawn once (its own seeded stream). Once a best model with
// inlier ratio w exists, a model that could beat it has (about) at least w m inliers on the
// subset, K ~ Binomial(m, >= w); a model with
//     K < m w - 3 sqrt(m w (1 - w)) - 1
// is rejected without scoring on all the data (a model as good as the best is rejected with
// probability ~0.1%, which the stopping rule below ignores). Estimators with set_preemption
// apply the same bound to partial models (before an expensive solver stage). Full MSAC scoring
// still stops as soon as its partial sum exceeds the best score.
//
// Stopping rule (adaptive number of iterations): with inlier ratio w of the best model so far, a
// sample is all-inlier with probability w^s, so after k samples the probability of never having
// drawn one is (1 - w^s)^k. Requiring it to be <= 1 - confidence gives
//     k >= log(1 - confidence) / log(1 - w^s),
// recomputed after each new best model and clamped to [min_iterations, max_iterations]. (w is the
// ratio of the LO-improved model, which is what makes LO-RANSAC stop early.)
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "misc/random.h"

namespace radsfm::robust {

struct RansacOptions {
  double max_error = 12.0;  // inlier threshold, in the estimator's error units (pixels)
  int min_iterations = 100;
  int max_iterations = 10000;
  double confidence = 0.9999;  // for the adaptive stopping rule above
  uint64_t seed = 0;
  bool lo = true;           // local optimisation on every new best model
  int lo_max_rounds = 4;    // inliers -> refine -> rescore rounds per LO run (while improving)
  int lo_max_points = 500;  // LO in the loop refines on at most this many inliers (0: all)
  int lo_max_runs = 10;     // LO runs in the loop (the final refinement is not counted)
  bool final_refinement = true;
  int preemptive_points = 100;  // subset of the preemptive test (0: off; off if N <= 2 m)

  void check() const {
    if (!(max_error > 0) || !std::isfinite(max_error))
      throw std::invalid_argument("max_error must be positive and finite");
    if (min_iterations < 0) throw std::invalid_argument("min_iterations must be >= 0");
    if (max_iterations < 1) throw std::invalid_argument("max_iterations must be >= 1");
    if (min_iterations > max_iterations)
      throw std::invalid_argument("min_iterations must be <= max_iterations");
    if (!(confidence > 0 && confidence < 1))
      throw std::invalid_argument("confidence must be in (0, 1)");
    if (lo_max_rounds < 1) throw std::invalid_argument("lo_max_rounds must be >= 1");
    if (lo_max_points < 0) throw std::invalid_argument("lo_max_points must be >= 0");
    if (lo_max_runs < 0) throw std::invalid_argument("lo_max_runs must be >= 0");
    if (preemptive_points < 0) throw std::invalid_argument("preemptive_points must be >= 0");
  }
};

struct RansacStats {
  bool found = false;       // a model was found (at least one generated model was scored)
  int iterations = 0;       // samples drawn
  int num_inliers = 0;      // of the returned model
  double inlier_ratio = 0;  // num_inliers / num_data
  double best_score = std::numeric_limits<double>::infinity();  // MSAC score of the returned model
  int lo_runs = 0;              // refine_model calls during the loop (LO)
  int refinements = 0;          // refine_model calls of the final refinement
  long models_evaluated = 0;    // models generated in the loop (= preempted + scored_full)
  long models_preempted = 0;    // rejected by the preemptive test
  long models_scored_full = 0;  // scored on all the data (possibly stopped early)
  int lo_skipped = 0;           // new best models whose LO was skipped (same inlier set, budget)
};

// k = log(1 - confidence) / log(1 - w^s), clamped to [min_iterations, max_iterations] (see above).
inline int ransac_required_iterations(double inlier_ratio, int sample_size, double confidence,
                                      int min_iterations, int max_iterations) {
  const double w = std::clamp(inlier_ratio, 0.0, 1.0);
  const double ws = std::pow(w, sample_size);
  double k;
  if (ws >= 1.0)
    k = 0;
  else if (ws <= 0.0)
    k = std::numeric_limits<double>::infinity();
  else
    k = std::ceil(std::log(1.0 - confidence) / std::log1p(-ws));
  if (!(k < static_cast<double>(max_iterations))) return max_iterations;
  return std::max(min_iterations, static_cast<int>(k));
}

// Draws `s` distinct indices in [0, n) into *sample (rejection on duplicates; s << n in practice).
inline void draw_sample(SplitMix64* rng, int n, int s, std::vector<int>* sample) {
  sample->clear();
  while (static_cast<int>(sample->size()) < s) {
    const int i = static_cast<int>(rng->uniform_int(static_cast<uint64_t>(n)));
    if (std::find(sample->begin(), sample->end(), i) == sample->end()) sample->push_back(i);
  }
}

// The preemptive test's bound: models with fewer inliers than this on a subset of m points
// cannot (with probability ~0.1%) be as good as a model of inlier ratio w (see above).
inline int preemptive_min_inliers(int m, double w) {
  w = std::clamp(w, 0.0, 1.0);
  const double k = m * w - 3.0 * std::sqrt(m * w * (1.0 - w)) - 1.0;
  return k > 0 ? static_cast<int>(std::ceil(k)) : 0;
}

namespace detail {

template <class E, class M, class = void>
struct HasCountInliers : std::false_type {};
template <class E, class M>
struct HasCountInliers<
    E, M,
    std::void_t<decltype(std::declval<const E&>().count_inliers(
        std::declval<const M&>(), 0.0, std::declval<const std::vector<int>&>()))>>
    : std::true_type {};

template <class E, class = void>
struct HasSetPreemption : std::false_type {};
template <class E>
struct HasSetPreemption<E, std::void_t<decltype(std::declval<E&>().set_preemption(
                               std::declval<const std::vector<int>&>(), 0, 0.0))>>
    : std::true_type {};

// At most max_points of idx, evenly strided (all if max_points <= 0).
inline void strided_subset(const std::vector<int>& idx, int max_points, std::vector<int>* out) {
  const size_t n = idx.size();
  if (max_points <= 0 || n <= static_cast<size_t>(max_points)) {
    *out = idx;
    return;
  }
  out->resize(max_points);
  for (int k = 0; k < max_points; ++k) (*out)[k] = idx[(static_cast<size_t>(k) * n) / max_points];
}

// Local optimisation: inliers -> refine -> rescore while the score strictly improves. The
// refinement sees at most max_points inliers (0: all).
template <typename Estimator, typename Model>
void local_optimization(Estimator& est, const RansacOptions& opt, int max_points, Model* model,
                        double* score, int* num_inliers, int* refine_calls) {
  std::vector<int> idx, prev, sub;
  for (int round = 0; round < opt.lo_max_rounds; ++round) {
    est.inliers(*model, opt.max_error, &idx);
    if (static_cast<int>(idx.size()) < est.sample_size()) return;
    if (round > 0 && idx == prev) return;  // same inlier set: refining again would not help
    prev = idx;
    Model cand = *model;
    strided_subset(idx, max_points, &sub);
    est.refine_model(sub, &cand);
    ++*refine_calls;
    int ni = 0;
    const double s =
        est.score_model(cand, opt.max_error, std::numeric_limits<double>::infinity(), &ni);
    if (!(s < *score)) return;
    *model = cand;
    *score = s;
    *num_inliers = ni;
  }
}

}  // namespace detail

// Runs LO-RANSAC; the best model goes to *best_model (untouched if none is found, stats.found =
// false) and, if given, its inlier indices (threshold max_error) to *inliers.
template <typename Estimator, typename Model>
RansacStats lo_ransac(Estimator& est, const RansacOptions& opt, Model* best_model,
                      std::vector<int>* inliers = nullptr) {
  opt.check();
  RansacStats stats;
  if (inliers) inliers->clear();
  const int n = est.num_data();
  const int s = est.sample_size();
  if (s < 1 || n < s) return stats;

  SplitMix64 rng(mix_seed(opt.seed, 0x5EED));
  std::vector<int> sample;
  std::vector<Model> models;
  double best_score = std::numeric_limits<double>::infinity();
  int best_inliers = 0;
  int required = opt.max_iterations;

  // Preemptive test subset (own stream, so the samples do not depend on it).
  constexpr bool kCanPreempt = detail::HasCountInliers<Estimator, Model>::value;
  const int m_pre = opt.preemptive_points;
  const bool preempt = kCanPreempt && m_pre > 0 && n > 2 * m_pre;
  std::vector<int> subset;
  if (preempt) {
    SplitMix64 rng_pre(mix_seed(opt.seed, 0x9EE));
    draw_sample(&rng_pre, n, m_pre, &subset);
  }
  int min_inliers = 0;  // on the subset, from the best model so far
  std::vector<int> lo_start, last_lo_start;
  bool have_lo_start = false;
  int lo_started = 0;  // LO runs (each of up to lo_max_rounds refine_model calls)

  int iter = 0;
  for (; iter < opt.max_iterations; ++iter) {
    if (iter >= opt.min_iterations && iter >= required) break;
    draw_sample(&rng, n, s, &sample);
    models.clear();
    if constexpr (detail::HasSetPreemption<Estimator>::value) {
      if (preempt) est.set_preemption(subset, min_inliers, opt.max_error);
    }
    est.generate_models(sample, &models);
    for (const Model& m : models) {
      ++stats.models_evaluated;
      if constexpr (kCanPreempt) {
        if (preempt && min_inliers > 0 &&
            est.count_inliers(m, opt.max_error, subset) < min_inliers) {
          ++stats.models_preempted;
          continue;
        }
      }
      ++stats.models_scored_full;
      int ni = 0;
      const double sc = est.score_model(m, opt.max_error, best_score, &ni);
      if (!(sc < best_score)) continue;
      *best_model = m;
      best_score = sc;
      best_inliers = ni;
      stats.found = true;
      if (opt.lo && lo_started < opt.lo_max_runs) {
        const int before = stats.lo_runs;
        Model cand = *best_model;
        double cs = best_score;
        int cn = best_inliers;
        // The LO of a model with the inlier set of an earlier LO run would repeat that run.
        est.inliers(cand, opt.max_error, &lo_start);
        if (have_lo_start && lo_start == last_lo_start) {
          ++stats.lo_skipped;
        } else {
          last_lo_start = lo_start;
          have_lo_start = true;
          ++lo_started;
          detail::local_optimization(est, opt, opt.lo_max_points, &cand, &cs, &cn, &stats.lo_runs);
          if (stats.lo_runs > before && cs < best_score) {
            *best_model = cand;
            best_score = cs;
            best_inliers = cn;
          }
        }
      } else if (opt.lo) {
        ++stats.lo_skipped;
      }
      required = ransac_required_iterations(static_cast<double>(best_inliers) / n, s,
                                            opt.confidence, opt.min_iterations, opt.max_iterations);
      if (preempt)
        min_inliers = preemptive_min_inliers(m_pre, static_cast<double>(best_inliers) / n);
    }
  }
  stats.iterations = iter;
  if (!stats.found) return stats;

  if (opt.final_refinement)
    detail::local_optimization(est, opt, 0, best_model, &best_score, &best_inliers,
                               &stats.refinements);

  stats.best_score = best_score;
  stats.num_inliers = best_inliers;
  stats.inlier_ratio = static_cast<double>(best_inliers) / n;
  if (inliers) est.inliers(*best_model, opt.max_error, inliers);
  return stats;
}

}  // namespace radsfm::robust
