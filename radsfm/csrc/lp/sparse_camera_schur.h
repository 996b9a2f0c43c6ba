// Sparse Cholesky of the camera Schur complement of the known-rotation IPM (lp/known_rotation_ipm).
//
// After the points are eliminated, the Newton system of one IPM iteration is, on the camera
// unknowns t (d per camera) and the common slack s,
//   [ A    b ] [dt]   [rt]
//   [ b^T  c ] [ds] = [rs],
// with A block-sparse: its (i, k) block is non-zero only where cameras i and k see a common
// point (or i = k). The s row b is dense. A is factorised by a simplicial sparse Cholesky with a
// fill-reducing (AMD) ordering, analysed once per LP (the pattern depends only on which cameras
// share points) and refactorised per IPM iteration; s is eliminated by the bordered solve
//   z = A^{-1} b,   ds = (rs - b^T A^{-1} rt) / (c - b^T z),   dt = A^{-1} rt - z ds.
// The values are written as d x d blocks (column-major), one per coupled camera pair (hi >= lo),
// and copied into the matrix by precomputed indices.
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <cstdint>
#include <vector>

namespace radsfm::lp {

class SparseCameraSchur {
 public:
  // pairs: keys of the coupled camera pairs, hi * num_cameras + lo with hi >= lo (duplicates
  // allowed); every diagonal block is added.
  SparseCameraSchur(int d, int num_cameras, std::vector<int64_t> pairs);

  // Index of the block (hi, lo), hi >= lo, among blocks(); -1 if not in the pattern.
  int block_id(int hi, int lo) const;
  int diagonal_block(int i) const { return diag_[i]; }
  double* block(int id) { return values_.data() + static_cast<size_t>(id) * d_ * d_; }
  void set_zero();
  int num_blocks() const { return static_cast<int>(keys_.size()); }

  // Non-zeros of the Cholesky factor and sum over its columns of nnz^2 (the flops of one
  // numerical factorisation, up to a constant), from the symbolic analysis.
  int64_t factor_nonzeros() const { return factor_nnz_; }
  double factor_flops() const { return factor_flops_; }

  // Factorises A (the blocks) with the border (b, c); retries with a growing diagonal shift
  // (relative to the largest diagonal entry) when A or the bordered system loses definiteness.
  bool factorise(const Eigen::VectorXd& border, double corner);
  // In place: (rt, rs) -> (dt, ds), ru of length d * num_cameras + 1.
  void solve(Eigen::VectorXd& ru) const;

 private:
  // SimplicialLLT, exposing the symbolic column counts of its analysis.
  struct Llt
      : Eigen::SimplicialLLT<Eigen::SparseMatrix<double>, Eigen::Lower, Eigen::AMDOrdering<int>> {
    const Eigen::VectorXi& column_counts() const { return m_nonZerosPerCol; }
  };

  int d_ = 2, ni_ = 0, n_ = 0;
  std::vector<int64_t> keys_;  // sorted unique pair keys
  std::vector<int> diag_;      // block id of (i, i)
  std::vector<double> values_;
  std::vector<int> value_index_;  // per block entry (column-major): index into the matrix values
  Eigen::SparseMatrix<double> A_;
  Llt llt_;
  Eigen::VectorXd b_, z_;
  double schur_s_ = 1.0;
  int64_t factor_nnz_ = 0;
  double factor_flops_ = 0.0;
};

}  // namespace radsfm::lp
