// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file errors.h
/// \brief Typed exceptions thrown by kdereg. Every message names the problem and the numbers.

#include <stdexcept>
#include <string>

namespace kdereg {

/// \brief Base class of every exception kdereg throws.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// \brief The input is malformed: wrong sizes, too few usable pairs, bad parameter values, unreadable files.
class InvalidInput : public Error {
 public:
  using Error::Error;
};

/// \brief The input is well formed but does not determine a unique rigid transform:
/// coincident or collinear points, or every pair weighted zero.
class DegenerateInput : public Error {
 public:
  using Error::Error;
};

}  // namespace kdereg
