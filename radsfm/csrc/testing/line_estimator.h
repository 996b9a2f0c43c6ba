// 2D line fitting estimator for lo_ransac (test/mock estimator): model (a, b, c) with
// a^2 + b^2 = 1, error = point-line distance |a x + b y + c|; sample of 2 points; refinement =
// total least squares on the inliers.
#pragma once

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <vector>

namespace radsfm::robust {

class LineEstimator {
 public:
  using Model = Eigen::Vector3d;

  explicit LineEstimator(const std::vector<Eigen::Vector2d>& pts, bool refine = true)
      : pts_(pts), refine_(refine) {}

  int sample_size() const { return 2; }
  int num_data() const { return static_cast<int>(pts_.size()); }

  void generate_models(const std::vector<int>& sample, std::vector<Model>* models) const {
    const Eigen::Vector2d& p = pts_[sample[0]];
    const Eigen::Vector2d& q = pts_[sample[1]];
    const Eigen::Vector2d d = q - p;
    const double len = d.norm();
    if (!(len > 1e-12)) return;
    const Eigen::Vector2d nrm(-d(1) / len, d(0) / len);
    models->emplace_back(nrm(0), nrm(1), -nrm.dot(p));
  }

  double error2(const Model& m, int i) const {
    const double e = m(0) * pts_[i](0) + m(1) * pts_[i](1) + m(2);
    return e * e;
  }

  double score_model(const Model& m, double thr, double best, int* num_inliers) const {
    const double thr2 = thr * thr;
    double s = 0;
    int ni = 0;
    for (int i = 0; i < num_data(); ++i) {
      const double e2 = error2(m, i);
      if (e2 < thr2) ++ni;
      s += std::min(e2, thr2);
      if (s > best) break;
    }
    *num_inliers = ni;
    return s;
  }

  void inliers(const Model& m, double thr, std::vector<int>* idx) const {
    idx->clear();
    for (int i = 0; i < num_data(); ++i)
      if (error2(m, i) < thr * thr) idx->push_back(i);
  }

  void refine_model(const std::vector<int>& idx, Model* m) const {
    if (!refine_ || idx.size() < 2) return;
    Eigen::Vector2d c = Eigen::Vector2d::Zero();
    for (int i : idx) c += pts_[i];
    c /= static_cast<double>(idx.size());
    Eigen::Matrix2d C = Eigen::Matrix2d::Zero();
    for (int i : idx) C += (pts_[i] - c) * (pts_[i] - c).transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(C);
    const Eigen::Vector2d nrm = es.eigenvectors().col(0);  // smallest eigenvalue: normal
    *m << nrm(0), nrm(1), -nrm.dot(c);
  }

 private:
  const std::vector<Eigen::Vector2d>& pts_;
  bool refine_;
};

}  // namespace radsfm::robust
