// A prefactored sparse symmetric solve for three right-hand sides at once (x, y, z of every
// vertex): one LDL^T factorisation, then triangular sweeps that read each factor entry once for
// all three coordinates.
#pragma once
#include <Eigen/SparseCore>
#include <vector>

#include "core/types.h"

namespace leman::model {

class Prefactored3 {
 public:
  /// Factorises the symmetric positive definite A (AMD ordering). Throws Error on failure.
  void factorize(const Eigen::SparseMatrix<double>& A);
  /// Solves A x = b for an n x 3 right-hand side. No allocation after the first call.
  void solve(const Positions& b, Positions& x);
  long size() const { return n_; }
  long factor_nonzeros() const { return long(val_.size()); }

 private:
  long n_ = 0;
  std::vector<int> perm_, colptr_, row_;  // b[i] goes to position perm_[i] of the factor's order
  std::vector<double> val_, inv_diag_;
  Positions work_;
};

}  // namespace leman::model
