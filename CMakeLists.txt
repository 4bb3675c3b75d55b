# SPDX-License-Identifier: BSD-3-Clause
cmake_minimum_required(VERSION 3.16)
# C is enabled because Debian 12's VTK (pulled in by PCLConfig) exports targets linking MPI::MPI_C.
project(kdereg VERSION 0.2.0 LANGUAGES C CXX
        DESCRIPTION "Robust rigid transform estimation by kernel-density weighting, with a PCL plugin")

option(KDEREG_BUILD_PCL "Build the PCL plugin (kdereg::pcl)" ON)
option(KDEREG_BUILD_APPS "Build the command-line tools" ON)
option(KDEREG_BUILD_TESTS "Build the GoogleTest suite" ON)
option(KDEREG_BUILD_BENCH "Build the benchmarks" OFF)
option(KDEREG_BUILD_FUZZ "Build the libFuzzer targets (clang)" OFF)
# The hand-eye solvers (src/handeye*.cpp: the largest units to compile).
# OFF only for builds that need the estimator alone (scripts/sanitize.sh's ThreadSanitizer and
# libFuzzer builds); the tools, the Python module and an installed package need them.
option(KDEREG_BUILD_HANDEYE "Build the hand-eye solvers into kdereg::core" ON)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
include(KderegWarnings)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)

# ---------------------------------------------------------------- core (Eigen only)
add_library(kdereg_core
  src/rigid_fit.cpp
  src/density.cpp
  src/fast_density.cpp
  src/fast_density_exact.cpp
  src/gaussian_kernel.cpp
  src/estimator.cpp
  src/density_grid.cpp
  src/pass_kernels.cpp
  src/pipeline.cpp
  src/plane_pipeline.cpp
  src/density_1d.cpp
  src/pair_view.cpp
  src/pass_workspace.cpp
  src/robust_start.cpp
  src/icp_probe.cpp
  src/table_reader.cpp
  src/pose.cpp)
if(KDEREG_BUILD_HANDEYE)
  target_sources(kdereg_core PRIVATE src/handeye.cpp src/handeye_evaluation.cpp
                 src/handeye_target.cpp src/handeye_target_closed_form.cpp
                 src/handeye_target_evaluation.cpp)
endif()
add_library(kdereg::core ALIAS kdereg_core)
set_target_properties(kdereg_core PROPERTIES OUTPUT_NAME kdereg_core EXPORT_NAME core
                      POSITION_INDEPENDENT_CODE ON)
target_compile_features(kdereg_core PUBLIC cxx_std_17)
# Options for the vector loops (src/target_clones.h), none of which changes a value: GCC vectorises
# selects only without trapping math (kernel rows, binned density), square roots only when they need
# not set errno (consensus scores; kdereg never reads errno), and -ffp-contract=off keeps FMAs out
# of the x86-64-v3/v4 clones so that they compute the baseline's values.
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  set_source_files_properties(src/gaussian_kernel.cpp PROPERTIES
                              COMPILE_OPTIONS "-fno-trapping-math")
  set_source_files_properties(src/robust_start.cpp PROPERTIES
                              COMPILE_OPTIONS "-fno-math-errno;-ffp-contract=off")
  set_source_files_properties(src/rigid_fit.cpp PROPERTIES COMPILE_OPTIONS "-ffp-contract=off")
  # The passes over a PairView: vector selects and square roots (neither changes a value).
  set_source_files_properties(src/pipeline.cpp src/pass_kernels.cpp src/density_grid.cpp
                              PROPERTIES COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math")
  set_source_files_properties(src/fast_density.cpp src/fast_density_exact.cpp PROPERTIES
                              COMPILE_OPTIONS "-ffp-contract=off;-fno-trapping-math")
endif()
# kdereg/version.h: the project version as macros, for the library's users and the tools' --version.
configure_file(cmake/version.h.in ${CMAKE_CURRENT_BINARY_DIR}/include/kdereg/version.h @ONLY)
target_include_directories(kdereg_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(kdereg_core PUBLIC Eigen3::Eigen)
# Both cores for the density and the fit; every parallel sum has a fixed order, so the results do
# not depend on the thread count (include/kdereg/fast_density.h).
option(KDEREG_USE_OPENMP "Parallelise the density evaluators and the rigid fit with OpenMP" ON)
if(KDEREG_USE_OPENMP)
  find_package(OpenMP COMPONENTS CXX)
  if(OpenMP_CXX_FOUND)
    target_link_libraries(kdereg_core PRIVATE OpenMP::OpenMP_CXX)
  endif()
endif()
kdereg_set_warnings(kdereg_core)

# ---------------------------------------------------------------- PCL plugin
if(KDEREG_BUILD_PCL)
  include(KderegFindPCL)
  add_library(kdereg_pcl pcl_plugin/src/transformation_estimation_kde_base.cpp
                         pcl_plugin/src/transformation_estimation_kde.cpp
                         pcl_plugin/src/transformation_estimation_point_to_plane_kde.cpp
                         pcl_plugin/src/icp_kde.cpp
                         pcl_plugin/src/correspondence_rejection_kde.cpp
                         pcl_plugin/src/icp_normals.cpp)
  add_library(kdereg::pcl ALIAS kdereg_pcl)
  set_target_properties(kdereg_pcl PROPERTIES OUTPUT_NAME kdereg_pcl EXPORT_NAME pcl
                        POSITION_INDEPENDENT_CODE ON)
  target_include_directories(kdereg_pcl PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/pcl_plugin/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/kdereg/pcl>)
  # PCL's imported targets carry its compile definitions and options, so a program linking
  # kdereg::pcl agrees with PCL and the plugin on Eigen's alignment flags.
  target_link_libraries(kdereg_pcl PUBLIC kdereg::core ${PCL_LIBRARIES})
  kdereg_set_warnings(kdereg_pcl)
endif()

# ---------------------------------------------------------------- apps, tests, benchmarks
if(KDEREG_BUILD_APPS)
  add_subdirectory(apps)
endif()
if(KDEREG_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(KDEREG_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(KDEREG_BUILD_FUZZ)
  add_subdirectory(fuzz)
endif()

# ---------------------------------------------------------------- Python module (python/)
include(KderegPython)
if(NOT KDEREG_BUILD_HANDEYE AND (KDEREG_BUILD_APPS OR KDEREG_BUILD_BENCH OR KDEREG_BUILD_PYTHON))
  message(FATAL_ERROR "KDEREG_BUILD_HANDEYE=OFF builds the estimator alone: turn off "
                      "KDEREG_BUILD_APPS, KDEREG_BUILD_BENCH and KDEREG_BUILD_PYTHON with it")
endif()

# ---------------------------------------------------------------- install + package
install(DIRECTORY include/kdereg DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(FILES LICENSE DESTINATION ${CMAKE_INSTALL_DOCDIR} RENAME copyright)
install(FILES CHANGELOG.md README.md DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/include/kdereg/version.h
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/kdereg)
set(_kdereg_targets kdereg_core)
if(KDEREG_BUILD_PCL)
  install(DIRECTORY pcl_plugin/include/pcl DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/kdereg/pcl)
  list(APPEND _kdereg_targets kdereg_pcl)
endif()
install(TARGETS ${_kdereg_targets} EXPORT kderegTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
set(KDEREG_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/kdereg)
install(EXPORT kderegTargets NAMESPACE kdereg:: DESTINATION ${KDEREG_CMAKE_DIR})
set(KDEREG_WITH_PCL ${KDEREG_BUILD_PCL})
if(KDEREG_USE_OPENMP AND OpenMP_CXX_FOUND)
  set(KDEREG_WITH_OPENMP ON)
else()
  set(KDEREG_WITH_OPENMP OFF)
endif()
configure_package_config_file(cmake/kdereg-config.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/kdereg-config.cmake INSTALL_DESTINATION ${KDEREG_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/kdereg-config-version.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/kdereg-config.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/kdereg-config-version.cmake
              cmake/KderegFindPCL.cmake
        DESTINATION ${KDEREG_CMAKE_DIR})

# ---------------------------------------------------------------- Debian package
# `cpack -G DEB` in the build directory writes kdereg_<version>_amd64.deb: the libraries, headers,
# CMake package and tools of `cmake --install`, under /usr. Depends: the shared libraries the tools
# load, and the -dev packages a consumer's find_package(kdereg) needs (kdereg-config.cmake finds
# Eigen, OpenMP and PCL; PCL's own config finds Boost, FLANN and VTK through libpcl-dev).
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME kdereg)
set(CPACK_PACKAGE_VENDOR "the kdereg authors")
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "${PROJECT_DESCRIPTION}")
set(CPACK_PACKAGE_DESCRIPTION "kdereg estimates the rigid transform between paired 3D points \
while ignoring gross errors, by weighting every pair with the kernel density of its residual \
(Zhang, Qu, Xu, Zou 2017): a C++17 library (kdereg::core), a PCL 1.13 plugin \
(pcl::registration::TransformationEstimationKDE, kdereg::pcl) and the tools kdereg_handeye, \
kdereg_estimate, kdereg_icp and kdereg_simulate; the Python module kdereg when built.")
set(CPACK_RESOURCE_FILE_LICENSE ${CMAKE_CURRENT_SOURCE_DIR}/LICENSE)
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_MAINTAINER "the kdereg authors")
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_PACKAGE_ARCHITECTURE amd64)
set(CPACK_DEBIAN_PACKAGE_DEPENDS
    "libc6, libgcc-s1, libstdc++6, libgomp1, libboost-program-options1.74.0, libyaml-cpp0.7, \
libpcl-common1.13, libpcl-filters1.13, libpcl-io1.13, libpcl-kdtree1.13, libpcl-registration1.13, \
libpcl-sample-consensus1.13, libpcl-search1.13, libpcl-dev (>= 1.13), libpcl-dev (<< 1.14), \
libeigen3-dev (>= 3.3)${KDEREG_DEB_PYTHON_DEPENDS}")
set(CPACK_DEBIAN_PACKAGE_SUGGESTS "gnuplot-nox")
include(CPack)
