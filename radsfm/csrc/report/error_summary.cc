#include "report/error_summary.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <stdexcept>

namespace radsfm {
namespace {

// The order statistics of v (n finite values) at the positions kth (each < n), by radix
// selection: the doubles' bits, made monotonic, give each value one of 2^16 buckets by their top
// 16 bits (sign, exponent, 4 mantissa bits: 16 buckets an octave); one counting pass finds the
// bucket and the rank inside it of every wanted position, a second gathers those buckets' values,
// and nth_element finds each inside its bucket. Two linear passes instead of a selection over all
// of v per position (std::nth_element alone was 3x slower than numpy's vectorised partition).
uint64_t monotonic_key(double x) {
  uint64_t u;
  std::memcpy(&u, &x, 8);
  return (u >> 63) ? ~u : (u | (uint64_t{1} << 63));
}

std::vector<double> order_statistics(const double* v, int64_t n, const std::vector<int64_t>& kth) {
  std::vector<double> out(kth.size());
  if (n <= 4096) {  // small: a copy and a selection per position beat the 2^16 bucket counts
    std::vector<double> w(v, v + n);
    for (size_t j = 0; j < kth.size(); ++j) {
      std::nth_element(w.begin(), w.begin() + kth[j], w.end());
      out[j] = w[kth[j]];
    }
    return out;
  }
  constexpr int kShift = 48;
  std::vector<int64_t> count(size_t{1} << (64 - kShift), 0);
  for (int64_t i = 0; i < n; ++i) ++count[monotonic_key(v[i]) >> kShift];
  // bucket of each wanted position, and its rank there
  std::vector<std::pair<int64_t, int64_t>> order(kth.size());  // (position, index in kth)
  for (size_t j = 0; j < kth.size(); ++j) order[j] = {kth[j], static_cast<int64_t>(j)};
  std::sort(order.begin(), order.end());
  std::vector<uint64_t> bucket(kth.size());
  std::vector<int64_t> rank(kth.size());
  {
    uint64_t b = 0;
    int64_t below = 0;  // values in buckets before b
    for (const auto& [k, j] : order) {
      while (below + count[b] <= k) below += count[b++];
      bucket[j] = b, rank[j] = k - below;
    }
  }
  std::vector<uint64_t> wanted(bucket);
  std::sort(wanted.begin(), wanted.end());
  wanted.erase(std::unique(wanted.begin(), wanted.end()), wanted.end());
  std::vector<std::vector<double>> values(wanted.size());
  std::vector<int32_t> slot(count.size(), -1);
  for (size_t w = 0; w < wanted.size(); ++w) {
    slot[wanted[w]] = static_cast<int32_t>(w);
    values[w].reserve(static_cast<size_t>(count[wanted[w]]));
  }
  for (int64_t i = 0; i < n; ++i) {
    const int32_t w = slot[monotonic_key(v[i]) >> kShift];
    if (w >= 0) values[w].push_back(v[i]);
  }
  for (size_t j = 0; j < kth.size(); ++j) {
    std::vector<double>& in =
        values[std::lower_bound(wanted.begin(), wanted.end(), bucket[j]) - wanted.begin()];
    std::nth_element(in.begin(), in.begin() + rank[j], in.end());
    out[j] = in[rank[j]];
  }
  return out;
}

// numpy's median of a non-empty range: the middle value, or (a + b) / 2 of the middle two.
double median_of(const double* b, const double* e) {
  const int64_t n = e - b, k = n / 2;
  if (n % 2) return order_statistics(b, n, {k})[0];
  const std::vector<double> m = order_statistics(b, n, {k - 1, k});
  return (m[0] + m[1]) / 2.0;
}

}  // namespace

ErrorSummary summarize_errors(const double* x, int64_t n, const uint8_t* mask,
                              const std::vector<double>& percents, double hist_max, int hist_bins) {
  ErrorSummary s;
  // the selected finite values, copied into a buffer of the right size (not zero-filled first);
  // the sums in locals (a push_back per value kept them in memory: 4x slower)
  std::unique_ptr<double[]> buf(new double[std::max<int64_t>(n, 1)]);
  double* v = buf.get();
  const bool hist = hist_max > 0.0 && hist_bins > 0;
  if (hist) s.histogram.assign(hist_bins, 0);
  int64_t* h = hist ? s.histogram.data() : nullptr;
  const double scale = hist ? static_cast<double>(hist_bins) / hist_max : 0.0;
  double sum = 0.0, sum2 = 0.0, mx = -std::numeric_limits<double>::infinity();
  int64_t count = 0, non_finite = 0, over = 0;
  for (int64_t k = 0; k < n; ++k) {
    if (mask && !mask[k]) continue;
    const double e = x[k];
    if (!std::isfinite(e)) {
      ++non_finite;
      continue;
    }
    v[count++] = e;
    sum += e, sum2 += e * e, mx = std::max(mx, e);
    if (h) {
      // floor(f) clamped to [0, bins - 1], without a call to floor (no SSE4.1 round here):
      // floor(f) <= 0 iff f < 1, floor(f) >= bins - 1 iff f >= bins - 1, else truncation
      const double f = e * scale;
      const int b = f < 1.0 ? 0 : f >= hist_bins - 1 ? hist_bins - 1 : static_cast<int>(f);
      ++h[b];
      over += e > hist_max;
    }
  }
  s.count = count, s.non_finite = non_finite, s.over = over;
  s.percentiles.assign(percents.size(), std::numeric_limits<double>::quiet_NaN());
  if (s.count == 0) return s;
  s.mean = sum / s.count, s.rms = std::sqrt(sum2 / s.count), s.max = mx;
  // numpy.percentile, method "linear": position q / 100 (n - 1) between order statistics k0 and
  // k0 + 1, and numpy's _lerp (from the upper one when t >= 0.5) for the same float.
  const int64_t m = s.count;
  std::vector<double> pos(percents.size());
  std::vector<int64_t> kth;
  for (size_t i = 0; i < percents.size(); ++i) {
    if (!(percents[i] >= 0.0 && percents[i] <= 100.0))
      throw std::invalid_argument("summarize_errors: percents must be in [0, 100]");
    pos[i] = percents[i] / 100.0 * static_cast<double>(m - 1);
    const int64_t k0 = static_cast<int64_t>(std::floor(pos[i]));
    kth.push_back(k0);
    kth.push_back(std::min(k0 + 1, m - 1));
  }
  const std::vector<double> at = order_statistics(v, m, kth);
  for (size_t i = 0; i < percents.size(); ++i) {
    const double a = at[2 * i], b = at[2 * i + 1], t = pos[i] - std::floor(pos[i]);
    const double d = b - a;
    s.percentiles[i] = t >= 0.5 ? b - d * (1.0 - t) : a + d * t;
  }
  return s;
}

std::vector<RadiusBin> errors_by_radius(const double* radius, const double* before,
                                        const double* after, const uint8_t* keep, int64_t n,
                                        int bins, std::vector<double>* edges) {
  if (bins < 1 || bins > 127) throw std::invalid_argument("errors_by_radius: bins in [1, 127]");
  double top = 1.0;
  for (int64_t k = 0; k < n; ++k)
    if (std::isfinite(radius[k])) top = std::max(top, radius[k]);
  // numpy.linspace(0, top, bins + 1): k * (top / bins), the last edge exactly top
  edges->resize(bins + 1);
  const double step = top / bins;
  for (int k = 0; k <= bins; ++k) (*edges)[k] = static_cast<double>(k) * step;
  (*edges)[bins] = top;
  std::vector<int8_t> bin_of(static_cast<size_t>(n));
  std::vector<RadiusBin> out(bins);
  std::vector<int64_t> start_before(bins + 1, 0), start_after(bins + 1, 0);
  for (int64_t k = 0; k < n; ++k) {
    const double r = radius[k];
    int b = -1;
    if (std::isfinite(r) && r >= 0.0) {
      // searchsorted(edges, r, side="right") - 1, the last edge in the last bin: the quotient's
      // bin, moved by one where rounding puts r on the other side of an edge
      b = static_cast<int>(std::min<double>(r / step, bins - 1));
      if (b > 0 && r < (*edges)[b]) --b;
      if (b < bins - 1 && r >= (*edges)[b + 1]) ++b;
      ++out[b].observations;
      if (keep[k]) {
        ++out[b].kept;
        if (std::isfinite(before[k])) ++start_before[b + 1];
        if (std::isfinite(after[k])) ++start_after[b + 1];
      }
    }
    bin_of[k] = static_cast<int8_t>(b);
  }
  for (int b = 0; b < bins; ++b) {
    out[b].count_before = start_before[b + 1], out[b].count_after = start_after[b + 1];
    start_before[b + 1] += start_before[b], start_after[b + 1] += start_after[b];
  }
  // the kept finite errors bin by bin (a counting sort: each bin's run in observation order, so
  // its sum is accumulated in the order numpy's bincount does)
  std::vector<double> run_before(start_before[bins]), run_after(start_after[bins]);
  std::vector<int64_t> at_before(start_before.begin(), start_before.end() - 1);
  std::vector<int64_t> at_after(start_after.begin(), start_after.end() - 1);
  for (int64_t k = 0; k < n; ++k) {
    const int b = bin_of[k];
    if (b < 0 || !keep[k]) continue;
    if (std::isfinite(before[k])) run_before[at_before[b]++] = before[k];
    if (std::isfinite(after[k])) run_after[at_after[b]++] = after[k];
  }
  for (int b = 0; b < bins; ++b) {
    double sb = 0.0, sa = 0.0;
    for (int64_t i = start_before[b]; i < start_before[b + 1]; ++i) sb += run_before[i];
    for (int64_t i = start_after[b]; i < start_after[b + 1]; ++i) sa += run_after[i];
    RadiusBin& o = out[b];
    if (o.count_before) {
      o.mean_before = sb / o.count_before;
      o.median_before =
          median_of(run_before.data() + start_before[b], run_before.data() + start_before[b + 1]);
    }
    if (o.count_after) {
      o.mean_after = sa / o.count_after;
      o.median_after =
          median_of(run_after.data() + start_after[b], run_after.data() + start_after[b + 1]);
    }
  }
  return out;
}

void radius_from_principal_point(const int32_t* obs_image, const double* obs_xy, int64_t n,
                                 const double* cx, const double* cy, const double* inv_half_diag,
                                 double* radius) {
  for (int64_t k = 0; k < n; ++k) {
    const int32_t i = obs_image[k];
    const double dx = obs_xy[2 * k] - cx[i], dy = obs_xy[2 * k + 1] - cy[i];
    radius[k] = std::sqrt(dx * dx + dy * dy) * inv_half_diag[i];  // pixels: no overflow to guard
  }
}

}  // namespace radsfm
