// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The accuracy study on the real eye-to-base dataset (data/handeye, Jin et al. 2023): K-fold
// cross-validated reconstruction error of every method that has a pose-mode form, repeated over
// shuffles of the folds. See docs/ACCURACY.md.

#include <ostream>
#include <string>

namespace kdereg::bench {

/// Runs the study on `dir`/POSES.txt with each of the marker files MARKERS.txt and
/// MARKERS_corner0.txt (5 folds of whole poses, `repeats` shuffles), writes `csv_path` and a
/// markdown section to `md`. Throws kdereg::InvalidInput on unreadable data.
void realDataStudy(const std::string& dir, int repeats, const std::string& csv_path,
                   std::ostream& md);

}  // namespace kdereg::bench
