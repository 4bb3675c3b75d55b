// SPDX-License-Identifier: BSD-3-Clause
#include "pass_workspace.h"

namespace kdereg::detail {

namespace {
template <typename T>
void freeAbove(std::vector<T>& v, std::size_t limit) {
  if (v.capacity() > limit) std::vector<T>().swap(v);
}
}  // namespace

void PassWorkspace::trim() {
  freeAbove(state, kKeptStateBytes);
  trimGrids();
}

void PassWorkspace::trimGrids() {
  for (auto& c : counts) freeAbove(c, kKeptGridNodes);
  freeAbove(values, kKeptGridNodes);
  freeAbove(other, kKeptGridNodes);
  freeAbove(rows, kKeptGridNodes);
}

std::size_t PassWorkspace::bytes() const {
  std::size_t b = state.capacity() + rows.capacity() +
                  sizeof(double) * (values.capacity() + other.capacity());
  for (const auto& c : counts) b += sizeof(std::int64_t) * c.capacity();
  return b;
}

PassWorkspace& passWorkspace() {
  static thread_local PassWorkspace w;
  return w;
}

}  // namespace kdereg::detail
