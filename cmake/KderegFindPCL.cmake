# SPDX-License-Identifier: BSD-3-Clause
# Finds PCL 1.13 the way Debian 12 needs it. Used by kdereg's own build and by the installed
# kdereg-config.cmake, so that a consumer gets exactly the same PCL.
# Debian 12's VTK (pulled in by PCLConfig) exports targets that link MPI::MPI_C: C must be enabled
# and MPI found before PCL, or the configure step fails.
get_property(_kdereg_langs GLOBAL PROPERTY ENABLED_LANGUAGES)
if(NOT "C" IN_LIST _kdereg_langs)
  enable_language(C)
endif()
find_package(MPI QUIET COMPONENTS C)
find_package(PCL 1.13 REQUIRED COMPONENTS common registration io kdtree search sample_consensus
             features)
