// Sparse camera Schur complement; see the header.
#include "lp/sparse_camera_schur.h"

#include <algorithm>
#include <cmath>

namespace radsfm::lp {

SparseCameraSchur::SparseCameraSchur(int d, int num_cameras, std::vector<int64_t> pairs)
    : d_(d), ni_(num_cameras), n_(d * num_cameras) {
  for (int i = 0; i < ni_; ++i) pairs.push_back(static_cast<int64_t>(i) * ni_ + i);
  std::sort(pairs.begin(), pairs.end());
  pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
  keys_ = std::move(pairs);
  diag_.resize(ni_);
  for (int i = 0; i < ni_; ++i) diag_[i] = block_id(i, i);
  values_.assign(keys_.size() * d_ * d_, 0.0);

  // The lower triangle of A: all entries of the off-diagonal blocks, the lower half of the
  // diagonal ones.
  std::vector<Eigen::Triplet<double>> trip;
  trip.reserve(keys_.size() * d_ * d_);
  for (const int64_t key : keys_) {
    const int hi = static_cast<int>(key / ni_), lo = static_cast<int>(key % ni_);
    for (int b = 0; b < d_; ++b)
      for (int a = 0; a < d_; ++a)
        if (hi > lo || a >= b) trip.emplace_back(d_ * hi + a, d_ * lo + b, 0.0);
  }
  A_.resize(n_, n_);
  A_.setFromTriplets(trip.begin(), trip.end());
  A_.makeCompressed();
  value_index_.assign(values_.size(), -1);
  const int* outer = A_.outerIndexPtr();
  const int* inner = A_.innerIndexPtr();
  for (size_t id = 0; id < keys_.size(); ++id) {
    const int hi = static_cast<int>(keys_[id] / ni_), lo = static_cast<int>(keys_[id] % ni_);
    for (int b = 0; b < d_; ++b) {
      const int col = d_ * lo + b;
      for (int a = 0; a < d_; ++a) {
        const int row = d_ * hi + a;
        if (row < col) continue;
        const int* p = std::lower_bound(inner + outer[col], inner + outer[col + 1], row);
        value_index_[id * d_ * d_ + b * d_ + a] = static_cast<int>(p - inner);
      }
    }
  }
  llt_.analyzePattern(A_);
  const Eigen::VectorXi& counts = llt_.column_counts();
  for (Eigen::Index k = 0; k < counts.size(); ++k) {
    const double c = counts[k] + 1.0;  // strictly lower entries + the diagonal
    factor_nnz_ += counts[k] + 1;
    factor_flops_ += c * c;
  }
}

int SparseCameraSchur::block_id(int hi, int lo) const {
  const int64_t key = static_cast<int64_t>(hi) * ni_ + lo;
  const auto it = std::lower_bound(keys_.begin(), keys_.end(), key);
  return it != keys_.end() && *it == key ? static_cast<int>(it - keys_.begin()) : -1;
}

void SparseCameraSchur::set_zero() { std::fill(values_.begin(), values_.end(), 0.0); }

bool SparseCameraSchur::factorise(const Eigen::VectorXd& border, double corner) {
  double* val = A_.valuePtr();
  for (size_t k = 0; k < values_.size(); ++k)
    if (value_index_[k] >= 0) val[value_index_[k]] = values_[k];
  b_ = border;
  double scale = std::abs(corner);
  for (int i = 0; i < ni_; ++i)
    for (int a = 0; a < d_; ++a)
      scale =
          std::max(scale, std::abs(values_[static_cast<size_t>(diag_[i]) * d_ * d_ + a * d_ + a]));
  scale = std::max(scale, 1e-300);
  // As the dense path: near the optimum the IPM weights span many orders of magnitude and A
  // (or the bordered system) can lose definiteness in floating point.
  for (double delta = 0.0; delta <= 1e-6; delta = delta == 0.0 ? 1e-14 : delta * 100) {
    llt_.setShift(delta * scale);
    llt_.factorize(A_);
    if (llt_.info() != Eigen::Success) continue;
    z_ = llt_.solve(b_);
    schur_s_ = corner + delta * scale - b_.dot(z_);
    if (std::isfinite(schur_s_) && schur_s_ > 0 && z_.allFinite()) return true;
  }
  return false;
}

void SparseCameraSchur::solve(Eigen::VectorXd& ru) const {
  const Eigen::VectorXd x = llt_.solve(ru.head(n_));
  const double ds = (ru[n_] - b_.dot(x)) / schur_s_;
  ru.head(n_) = x - z_ * ds;
  ru[n_] = ds;
}

}  // namespace radsfm::lp
