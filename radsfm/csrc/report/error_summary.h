// Summaries of per-observation reprojection errors for the reports, in one or two passes over
// the (up to millions of) errors: the order statistics, mean and histogram of a masked set, and
// the median / mean per bin of the distance from the principal point. numpy's way takes a mask,
// a copy and a partition per statistic; these return the same floats for the order statistics
// (numpy's default linear interpolation between the order statistics around q (n - 1) / 100, and
// the median as the middle value or the mean of the middle two).
#pragma once

#include <cstdint>
#include <limits>
#include <vector>

namespace radsfm {

struct ErrorSummary {
  int64_t count = 0;       // finite values selected
  int64_t non_finite = 0;  // selected values that are NaN or infinite (left out of the rest)
  double mean = std::numeric_limits<double>::quiet_NaN();
  double max = std::numeric_limits<double>::quiet_NaN();
  double rms = std::numeric_limits<double>::quiet_NaN();
  std::vector<double> percentiles;  // one per requested percent (NaN when count == 0)
  std::vector<int64_t> histogram;   // hist_bins counts over [0, hist_max] (see summarize_errors)
  int64_t over = 0;                 // values > hist_max
};

// The values x[k] with mask[k] (mask nullptr: all). percents in [0, 100]. hist_max > 0: also the
// counts of hist_bins bins of width hist_max / hist_bins, bin floor(x hist_bins / hist_max)
// clamped to [0, hist_bins - 1] (values <= 0 in the first, >= hist_max in the last).
ErrorSummary summarize_errors(const double* x, int64_t n, const uint8_t* mask,
                              const std::vector<double>& percents, double hist_max = 0.0,
                              int hist_bins = 0);

// Error against the distance from the principal point: bins equal intervals of the radius over
// [0, max(1, largest finite radius)] (edges as numpy.linspace computes them), half-open
// [lo, hi) except the last, [lo, hi]; a non-finite or negative radius is in no bin.
struct RadiusBin {
  int64_t observations = 0, kept = 0;
  int64_t count_before = 0, count_after = 0;  // kept and finite
  double median_before = 0.0, mean_before = 0.0, median_after = 0.0, mean_after = 0.0;
};
std::vector<RadiusBin> errors_by_radius(const double* radius, const double* before,
                                        const double* after, const uint8_t* keep, int64_t n,
                                        int bins, std::vector<double>* edges);

// |x - c| / (half diagonal) of each observation: obs_xy (n x 2), its image's row obs_image,
// per image the principal point (cx, cy) and 1 / half diagonal.
void radius_from_principal_point(const int32_t* obs_image, const double* obs_xy, int64_t n,
                                 const double* cx, const double* cy, const double* inv_half_diag,
                                 double* radius);

}  // namespace radsfm
