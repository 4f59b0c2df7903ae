#include "model/sparse_solve.h"

#include <Eigen/SparseCholesky>

#include "core/error.h"

namespace leman::model {

void Prefactored3::factorize(const Eigen::SparseMatrix<double>& A) {
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(A);
  check(ldlt.info() == Eigen::Success, "simulation: the system matrix could not be factorised");
  n_ = A.rows();
  // The strictly lower unit factor L (column-major), D, and the fill-reducing permutation.
  Eigen::SparseMatrix<double> L = ldlt.matrixL().nestedExpression();
  L.makeCompressed();
  colptr_.assign(L.outerIndexPtr(), L.outerIndexPtr() + n_ + 1);
  row_.assign(L.innerIndexPtr(), L.innerIndexPtr() + L.nonZeros());
  val_.assign(L.valuePtr(), L.valuePtr() + L.nonZeros());
  const Eigen::VectorXd d = ldlt.vectorD();
  inv_diag_.resize(size_t(n_));
  for (long i = 0; i < n_; ++i) inv_diag_[size_t(i)] = 1.0 / d[i];
  perm_.resize(size_t(n_));
  const auto& P = ldlt.permutationP();
  for (long i = 0; i < n_; ++i) perm_[size_t(i)] = P.size() ? P.indices()[i] : int(i);
  work_.resize(n_, 3);
}

void Prefactored3::solve(const Positions& b, Positions& x) {
  Positions& y = work_;
  for (long i = 0; i < n_; ++i) y.row(perm_[size_t(i)]) = b.row(i);
  // L y = b (unit diagonal, stored strictly lower).
  for (long j = 0; j < n_; ++j) {
    const double y0 = y(j, 0), y1 = y(j, 1), y2 = y(j, 2);
    for (int p = colptr_[size_t(j)]; p < colptr_[size_t(j) + 1]; ++p) {
      const long r = row_[size_t(p)];
      const double l = val_[size_t(p)];
      y(r, 0) -= l * y0;
      y(r, 1) -= l * y1;
      y(r, 2) -= l * y2;
    }
  }
  for (long j = 0; j < n_; ++j) y.row(j) *= inv_diag_[size_t(j)];
  // L^T y = D^-1 L^-1 b.
  for (long j = n_ - 1; j >= 0; --j) {
    double s0 = y(j, 0), s1 = y(j, 1), s2 = y(j, 2);
    for (int p = colptr_[size_t(j)]; p < colptr_[size_t(j) + 1]; ++p) {
      const long r = row_[size_t(p)];
      const double l = val_[size_t(p)];
      s0 -= l * y(r, 0);
      s1 -= l * y(r, 1);
      s2 -= l * y(r, 2);
    }
    y(j, 0) = s0;
    y(j, 1) = s1;
    y(j, 2) = s2;
  }
  x.resize(n_, 3);
  for (long i = 0; i < n_; ++i) x.row(i) = y.row(perm_[size_t(i)]);
}

}  // namespace leman::model
