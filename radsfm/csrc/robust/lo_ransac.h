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
//   };
//
// Loop: draw s distinct indices uniformly (own SplitMix64 stream from `seed`, so runs are
// reproducible and independent of other RNG users), generate models, score each; on every new best
// model, if `lo`, run local optimisation: inliers of the best -> refine_model -> rescore, repeated
// while the score strictly improves and the inlier set changes (at most lo_max_rounds). After the
// loop, if `final_refinement`, one more such local optimisation on the best model.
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
#include <vector>

#include "misc/random.h"

namespace radsfm::robust {

struct RansacOptions {
  double max_error = 12.0;  // inlier threshold, in the estimator's error units (pixels)
  int min_iterations = 100;
  int max_iterations = 10000;
  double confidence = 0.9999;  // for the adaptive stopping rule above
  uint64_t seed = 0;
  bool lo = true;         // local optimisation on every new best model
  int lo_max_rounds = 4;  // inliers -> refine -> rescore rounds per LO run (while improving)
  bool final_refinement = true;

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
  }
};

struct RansacStats {
  bool found = false;       // a model was found (at least one generated model was scored)
  int iterations = 0;       // samples drawn
  int num_inliers = 0;      // of the returned model
  double inlier_ratio = 0;  // num_inliers / num_data
  double best_score = std::numeric_limits<double>::infinity();  // MSAC score of the returned model
  int lo_runs = 0;      // refine_model calls during the loop (LO)
  int refinements = 0;  // refine_model calls of the final refinement
  long models_evaluated = 0;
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

namespace detail {

// Local optimisation: inliers -> refine -> rescore while the score strictly improves.
template <typename Estimator, typename Model>
void local_optimization(Estimator& est, const RansacOptions& opt, Model* model, double* score,
                        int* num_inliers, int* refine_calls) {
  std::vector<int> idx, prev;
  for (int round = 0; round < opt.lo_max_rounds; ++round) {
    est.inliers(*model, opt.max_error, &idx);
    if (static_cast<int>(idx.size()) < est.sample_size()) return;
    if (round > 0 && idx == prev) return;  // same inlier set: refining again would not help
    prev = idx;
    Model cand = *model;
    est.refine_model(idx, &cand);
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

  int iter = 0;
  for (; iter < opt.max_iterations; ++iter) {
    if (iter >= opt.min_iterations && iter >= required) break;
    draw_sample(&rng, n, s, &sample);
    models.clear();
    est.generate_models(sample, &models);
    for (const Model& m : models) {
      ++stats.models_evaluated;
      int ni = 0;
      const double sc = est.score_model(m, opt.max_error, best_score, &ni);
      if (!(sc < best_score)) continue;
      *best_model = m;
      best_score = sc;
      best_inliers = ni;
      stats.found = true;
      if (opt.lo)
        detail::local_optimization(est, opt, best_model, &best_score, &best_inliers,
                                   &stats.lo_runs);
      required = ransac_required_iterations(static_cast<double>(best_inliers) / n, s,
                                            opt.confidence, opt.min_iterations, opt.max_iterations);
    }
  }
  stats.iterations = iter;
  if (!stats.found) return stats;

  if (opt.final_refinement)
    detail::local_optimization(est, opt, best_model, &best_score, &best_inliers,
                               &stats.refinements);

  stats.best_score = best_score;
  stats.num_inliers = best_inliers;
  stats.inlier_ratio = static_cast<double>(best_inliers) / n;
  if (inliers) est.inliers(*best_model, opt.max_error, inliers);
  return stats;
}

}  // namespace radsfm::robust
