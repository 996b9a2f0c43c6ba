// Report statistics of per-observation errors (report/error_summary.h).
#include <nanobind/stl/optional.h>
#include <nanobind/stl/vector.h>

#include <optional>

#include "bindings/common.h"
#include "report/error_summary.h"

namespace radsfm::bindings {

void register_report(nb::module_& m) {
  m.def(
      "summarize_errors",
      [](const CArray<double>& x, const std::optional<CArray<bool>>& mask,
         const std::vector<double>& percents, double hist_max, int hist_bins) {
        const size_t n = x.shape(0);
        check_shape(x, {-1}, "x");
        const uint8_t* mk = nullptr;
        if (mask) {
          check_shape(*mask, {static_cast<long>(n)}, "mask");
          mk = reinterpret_cast<const uint8_t*>(mask->data());
        }
        ErrorSummary s;
        {
          nb::gil_scoped_release release;
          s = summarize_errors(x.data(), static_cast<int64_t>(n), mk, percents, hist_max,
                               hist_bins);
        }
        nb::dict d;
        d["count"] = s.count;
        d["non_finite"] = s.non_finite;
        d["mean"] = s.mean;
        d["max"] = s.max;
        d["rms"] = s.rms;
        d["percentiles"] = s.percentiles;
        const size_t nb_ = s.histogram.size();
        d["histogram"] = to_numpy(std::move(s.histogram), {nb_});
        d["over"] = s.over;
        return d;
      },
      nb::arg("x"), nb::arg("mask").none(), nb::arg("percents"), nb::arg("hist_max") = 0.0,
      nb::arg("hist_bins") = 0,
      "Of the finite x[mask]: count, non_finite (selected but not finite), mean, max, rms, "
      "percentiles (numpy.percentile's linear method, the same floats) and, with hist_max > 0, "
      "histogram: hist_bins counts of bin floor(x hist_bins / hist_max) clamped to the range, "
      "and over: how many exceed hist_max.");
  m.def(
      "errors_by_radius",
      [](const CArray<double>& radius, const CArray<double>& before, const CArray<double>& after,
         const CArray<bool>& keep, int bins) {
        const long n = static_cast<long>(radius.shape(0));
        check_shape(radius, {n}, "radius");
        check_shape(before, {n}, "before");
        check_shape(after, {n}, "after");
        check_shape(keep, {n}, "keep");
        std::vector<double> edges;
        std::vector<RadiusBin> rows;
        {
          nb::gil_scoped_release release;
          rows = errors_by_radius(radius.data(), before.data(), after.data(),
                                  reinterpret_cast<const uint8_t*>(keep.data()), n, bins, &edges);
        }
        nb::list out;
        for (const RadiusBin& r : rows) {
          nb::dict d;
          d["observations"] = r.observations;
          d["kept"] = r.kept;
          d["count_before"] = r.count_before;
          d["count_after"] = r.count_after;
          d["median_before"] = r.median_before;
          d["mean_before"] = r.mean_before;
          d["median_after"] = r.median_after;
          d["mean_after"] = r.mean_after;
          out.append(d);
        }
        return nb::make_tuple(edges, out);
      },
      nb::arg("radius"), nb::arg("before"), nb::arg("after"), nb::arg("keep"), nb::arg("bins") = 10,
      "(edges, rows): per bin of the radius over [0, max(1, max finite radius)] (numpy.linspace "
      "edges; [lo, hi), the last [lo, hi]) the observations, those kept, and of the kept finite "
      "errors before / after their count, median and mean (0 where the count is 0).");
  m.def(
      "radius_from_principal_point",
      [](const CArray<int32_t>& obs_image, const CArray<double>& obs_xy, const CArray<double>& cx,
         const CArray<double>& cy, const CArray<double>& inv_half_diag) {
        const size_t n = obs_image.shape(0);
        check_shape(obs_xy, {static_cast<long>(n), 2}, "obs_xy");
        const long ni = static_cast<long>(cx.shape(0));
        check_shape(cy, {ni}, "cy");
        check_shape(inv_half_diag, {ni}, "inv_half_diag");
        for (size_t k = 0; k < n; ++k)
          if (obs_image.data()[k] < 0 || obs_image.data()[k] >= ni)
            throw std::invalid_argument("obs_image out of range");
        std::vector<double> r(n);
        {
          nb::gil_scoped_release release;
          radius_from_principal_point(obs_image.data(), obs_xy.data(), static_cast<int64_t>(n),
                                      cx.data(), cy.data(), inv_half_diag.data(), r.data());
        }
        return to_numpy(std::move(r), {n});
      },
      nb::arg("obs_image"), nb::arg("obs_xy"), nb::arg("cx"), nb::arg("cy"),
      nb::arg("inv_half_diag"),
      "|xy - (cx, cy)| * inv_half_diag of each observation, per its image row obs_image.");
}

}  // namespace radsfm::bindings
