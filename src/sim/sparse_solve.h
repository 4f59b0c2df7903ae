// A prefactored sparse symmetric solve for three right-hand sides at once (x, y, z of every
// vertex): one LDL^T factorisation, then triangular sweeps that read each factor entry once for
// all three coordinates. The sweeps run on two threads: the elimination tree is cut into two
// groups of independent subtrees of about equal work, solved side by side, and the part above
// them (the top separators), solved alone.
//
// The factor's entries are stored in single precision (half the memory the sweeps read), or
// in half where that is accurate enough (factorize), and a supernode's products are taken in
// single precision; the work array that carries the solution between supernodes, D and
// everything outside the sweeps are in double. A solve is then accurate to about the condition
// number times 1e-7, relative, and within 1 % in half precision (or single is used): meant for
// solving for a correction (A dx = r, x += dx), where that error is relative to the correction
// and the next iteration removes it.
#pragma once
#include <Eigen/SparseCore>
#include <cstdint>
#include <vector>

#include "core/types.h"

namespace leman::model {

using Factor = float;  // a factor entry

class Prefactored3 {
 public:
  /// Factorises the symmetric positive definite A (METIS nested-dissection ordering). Throws
  /// Error on failure. With `allow_half`, the factor's entries are kept in half precision
  /// instead of single (half the memory again) where the processor converts them (F16C) and a
  /// probe shows it costs little: a solve with them within kHalfDifference (sparse_solve.cpp) of
  /// the same solve in single precision.
  void factorize(const Eigen::SparseMatrix<double>& A, bool allow_half = true);
  /// Solves A x = b for an n x 3 right-hand side. No allocation after the first call. The result
  /// is the same bit for bit on any number of threads.
  void solve(const Positions& b, Positions& x);
  /// Adds the solution of A dx = r to x (n x 3, sized already) and returns the largest |dx|
  /// entry, or NaN if any entry of x is not finite after it: one correction step. The same bit
  /// for bit on any number of threads.
  double solve_and_add(const Positions& r, Positions& x);
  long size() const { return n_; }
  long factor_nonzeros() const { return nonzeros_; }
  /// Entries the sweeps read: the factor's, and the zeros stored to keep supernodes dense.
  long stored_entries() const { return stored_; }
  /// Share of the factor's entries in the part solved on one thread (0 to 1).
  double serial_fraction() const { return serial_fraction_; }
  bool half_precision() const { return half_; }
  /// The probe's result: the largest relative difference, over x, y and z, between the solves
  /// with half- and single-precision entries (0 when there was no probe).
  double half_difference() const { return half_difference_; }

 private:
  /// The factor's columns of one part, as supernodes in the order a sweep visits them: runs of
  /// consecutive columns that share their rows below the run. Each one's values are its strictly
  /// lower triangle and then its block, in panels of four columns (the last narrower), each
  /// panel in groups of eight or four rows, column by column (sparse_solve.cpp, kPanel).
  struct Part {
    std::vector<int> first, width;   // supernode s: columns first[s] to first[s] + width[s] - 1
    std::vector<int> row_start;      // its rows below: row[row_start[s]] to row[row_start[s + 1] - 1]
    std::vector<int> row;            // factor row
    std::vector<int> target;         // where the forward sweep subtracts it (a row of the work
                                     // array: the row itself, or this part's own copy of a top row)
    std::vector<size_t> value_start;  // its values: value[value_start[s]] onwards
    std::vector<Factor> value;
    std::vector<std::uint16_t> half;  // or the values in half precision (value is then empty)
    std::vector<float> own;          // x, y and z of each column of the widest supernode
    std::vector<float> scratch;      // x, y and z of each row below the supernode with the most
    std::vector<int> column;         // every column of the part, in order
  };
  void probe_half(const Eigen::SparseMatrix<double>& A);  // chooses half_ (factorize)
  void sweep_part(Part& p, bool forward);  // forward (L y = b) or backward (L^T y = z)
  /// The sweeps, each part's own rows read from b and written to x by the thread sweeping it;
  /// with `add`, x += the solution. Returns the largest |entry| of the solution.
  double sweep(const Positions& b, Positions& x, bool add);

  long n_ = 0, nonzeros_ = 0, stored_ = 0;
  double serial_fraction_ = 1, half_difference_ = 0;
  bool half_ = false;
  std::vector<int> perm_;      // b[i] goes to position perm_[i] of the factor's order
  std::vector<int> original_;  // and position j holds b[original_[j]]
  std::vector<double> inv_diag_;
  Part side_[2], top_;
  std::vector<int> top_rows_;  // the top part's rows, where the sides' copies are added back
  std::vector<double> work_;   // 4 doubles per row: n factor rows, then each side's top copies
};

}  // namespace leman::model
