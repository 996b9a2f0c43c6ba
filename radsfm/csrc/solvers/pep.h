// Real solutions of a polynomial eigenvalue problem (PEP)
//     A(t) v = 0,   A(t) = sum_{k=0}^{n} t^k A_k,   A_k square (K x K),
// as used by the hidden-variable upgrade solvers (paper 001, Sec. 4.1.2, eq. (14); Kukelova,
// Bujnak, Pajdla, PAMI 2012).
//
// Linearisation (column-degree companion form). Let m_j be the degree of column j (largest k with
// A_k(:, j) != 0). Columns with m_j = 0 are deflated first: they enter A(t) only through a constant
// block C, so projecting the equations onto the left null space of C removes them (this exactly
// removes the infinite eigenvalues they would cause; if C is rank deficient every t solves the PEP
// and 0 solutions are returned). For the remaining q columns the state is
//     w = (v_j, t v_j, ..., t^(m_j - 1) v_j)_j       (size S = sum_j m_j, instead of n q for the
// textbook companion form: the zero rows/columns of the paper's "removing columns and rows which
// only contain zeros" never appear), and the PEP becomes the generalised eigenproblem L0 w = t L1 w
// (q projected equations + S - q shift equations t w_{j,k} = w_{j,k+1}).
//   * If L1 (i.e. the matrix of column-wise leading coefficients) is well conditioned, the
//     standard eigenproblem of the block companion matrix L1^{-1} L0 (formed with a q x q LU) is
//     balanced, reduced to Hessenberg form and solved by Francis QR for the eigenvalues only. The
//     matrix reduced is the companion's transpose with its blocks in decreasing degree: its shift
//     entries lie on the subdiagonal and the columns before the first dense one are already
//     reduced (D(3,3): the Householder reduction starts at column 6 of 28)
//     (misc/hessenberg_eigenvalues.h; about twice as fast as Eigen::EigenSolver's full real
//     Schur form at size 28, which remains the fallback) (fast path).
//   * Else, if L0 is well conditioned, the reversed problem L0^{-1} L1 w = (1/t) w is solved
//     (eigenvalues 1/t ~ 0 are the infinite ones and are dropped).
//   * Else Eigen::GeneralizedEigenSolver (real QZ) on (L0, L1); beta ~ 0 -> infinite, dropped.
// Before linearising, columns and rows are normalised and t is scaled (t = c s) so that the
// column leading and trailing coefficients are balanced on average (accuracy of the eigenvalues).
//
// A real eigenvalue t is accepted if |Im t| <= imag_tol * max(1, |t|) and t in (t_min, t_max].
// v is the right singular vector of A(t) of smallest singular value (unit norm, sign chosen so that
// its largest-magnitude entry is positive). No polishing is done here (the upgrade solvers polish
// on their own residuals).
#pragma once

#include <Eigen/Core>
#include <limits>
#include <vector>

namespace radsfm {

struct PepOptions {
  double imag_tol = 1e-8;  // relative tolerance on the imaginary part
  double t_min = -std::numeric_limits<double>::infinity();  // keep t in (t_min, t_max]
  double t_max = std::numeric_limits<double>::infinity();
  bool compute_vectors = true;
  double rcond_tol = 1e-10;  // below this the fast / reversed paths are not used
  // Balance the companion matrix (misc/hessenberg_eigenvalues.h) before the Hessenberg reduction
  // (fast path). The coefficients are already column/row normalised and t scaled, and on the
  // upgrade solvers' PEPs balancing on top costs digits: D(3,3), 1000 minimal instances, 981
  // solved to 1e-6 with it and 994 without (radial_upgrade_impl.h turns it off).
  bool balance = true;
};

struct PepStats {
  int size = 0;   // size S of the linearisation
  int path = -1;  // 0 = EigenSolver(L1^-1 L0), 1 = reversed, 2 = QZ, -1 = degenerate
};

// Appends real eigenvalues to *t (cleared first), sorted ascending, and, if requested, the
// corresponding unit null vectors to *v. Returns the number of real solutions (0 on degenerate
// input: empty / non-square / inconsistent sizes, identically singular A(t)).
int solve_pep_real(const std::vector<Eigen::MatrixXd>& A, std::vector<double>* t,
                   std::vector<Eigen::VectorXd>* v = nullptr, const PepOptions& opt = PepOptions(),
                   PepStats* stats = nullptr);

}  // namespace radsfm
