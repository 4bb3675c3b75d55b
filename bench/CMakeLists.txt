# SPDX-License-Identifier: BSD-3-Clause
# Benchmarks and studies (KDEREG_BUILD_BENCH). Each target is self-contained in its own block, so
# further targets (e.g. a Google Benchmark speed suite) can be added alongside.

# ---------------------------------------------------------------- icp_basin: ICP convergence study
# Success rate of PCL's point-to-point and point-to-plane ICP vs the initial offset, per estimator;
# see docs/ICP.md.
if(KDEREG_BUILD_PCL)
  add_executable(icp_basin icp_basin/icp_basin.cpp icp_basin/problems.cpp
                           icp_basin/point_to_point.cpp icp_basin/point_to_plane.cpp
                           icp_basin/problem_export.cpp)
  # tests/ for pcl/stanford_bunny.h, the bun4 reference pose shared with the ICP tests.
  target_include_directories(icp_basin PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/icp_basin
                             ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(icp_basin PRIVATE kdereg::pcl)
  find_package(Threads REQUIRED)
  target_link_libraries(icp_basin PRIVATE Threads::Threads)
  target_compile_definitions(icp_basin PRIVATE
    KDEREG_ICP_BASIN_DATA_DIR="${PROJECT_SOURCE_DIR}/data/pcl")
  kdereg_set_warnings(icp_basin)
endif()

# ---------------------------------------------------------------- accuracy: the accuracy study
# Paper replica + outlier sweep against the robust estimators users would pick instead; see
# docs/ACCURACY.md. Links PCL (for its RANSAC and SVD) in this program only.
if(KDEREG_BUILD_PCL)
  add_executable(accuracy accuracy/accuracy.cpp accuracy/methods.cpp accuracy/real_data.cpp)
  target_link_libraries(accuracy PRIVATE kdereg::pcl)
  target_compile_definitions(accuracy PRIVATE KDEREG_ACCURACY_DATA_DIR="${PROJECT_SOURCE_DIR}/data")
  find_package(Threads REQUIRED)
  target_link_libraries(accuracy PRIVATE Threads::Threads)
  kdereg_set_warnings(accuracy)
endif()

# ---------------------------------------------------------------- speed_bench: the speed suite
# Google Benchmark: PCL's SVD vs kdereg (interleaved calls of PCL's SVD, the floor, least squares,
# Params::icp() and Params{}; hand-eye scale, density evaluators, ICP end to end on cturtle and on a
# 10⁶-point cloud; one point-to-plane ICP iteration with PCL's LLS and with KDE in
# icp_iteration_bench.cpp); bench/speed/run_speed.py runs it and writes docs/BENCHMARKS.md.
if(KDEREG_BUILD_PCL)
  find_package(benchmark QUIET)
  if(benchmark_FOUND)
    add_executable(speed_bench speed/speed_bench.cpp speed/icp_iteration_bench.cpp)
    target_link_libraries(speed_bench PRIVATE kdereg::pcl benchmark::benchmark)
    if(KDEREG_USE_OPENMP AND OpenMP_CXX_FOUND)  # the floor reference uses both cores too
      target_link_libraries(speed_bench PRIVATE OpenMP::OpenMP_CXX)
    endif()
    target_compile_definitions(speed_bench PRIVATE
      KDEREG_SPEED_DATA_DIR="${PROJECT_SOURCE_DIR}/data/pcl")
    kdereg_set_warnings(speed_bench)
    # Per-call replay of the estimator inside ICP (see the file's header).
    add_executable(icp_replay speed/icp_replay.cpp)
    target_link_libraries(icp_replay PRIVATE kdereg::pcl)
    target_compile_definitions(icp_replay PRIVATE
      KDEREG_SPEED_DATA_DIR="${PROJECT_SOURCE_DIR}/data/pcl")
    kdereg_set_warnings(icp_replay)
    # The first point-to-plane ICP iteration of the speed benchmark's start, taken apart.
    add_executable(plane_first_step speed/plane_first_step.cpp)
    target_link_libraries(plane_first_step PRIVATE kdereg::pcl)
    target_compile_definitions(plane_first_step PRIVATE
      KDEREG_SPEED_DATA_DIR="${PROJECT_SOURCE_DIR}/data/pcl")
    kdereg_set_warnings(plane_first_step)
    # The stratified sample's size against the final estimate (bench/speed/sample_size.sh).
    add_executable(sample_size_study speed/sample_size_study.cpp)
    target_link_libraries(sample_size_study PRIVATE kdereg::core)
    kdereg_set_warnings(sample_size_study)
    # The large-n passes' density against the exact sum (docs/BENCHMARKS.md).
    add_executable(weights_vs_exact speed/weights_vs_exact.cpp)
    target_link_libraries(weights_vs_exact PRIVATE kdereg::core)
    kdereg_set_warnings(weights_vs_exact)
    # The density rounds on the stratified sample against rounds over all pairs (docs/BENCHMARKS.md).
    add_executable(sampled_rounds speed/sampled_rounds.cpp)
    target_link_libraries(sampled_rounds PRIVATE kdereg::core)
    kdereg_set_warnings(sampled_rounds)
    # 2·10⁷ pairs in one estimate, for the memory row of docs/BENCHMARKS.md.
    add_executable(pairs_2e7 speed/pairs_2e7.cpp)
    target_link_libraries(pairs_2e7 PRIVATE kdereg::pcl)
    kdereg_set_warnings(pairs_2e7)
  else()
    message(STATUS "Google Benchmark not found: speed_bench is not built")
  endif()
endif()
