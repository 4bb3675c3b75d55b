# SPDX-License-Identifier: BSD-3-Clause
find_package(GTest REQUIRED)
include(GoogleTest)

# Build time (docs/RELIABILITY.md, "Build time"): the test binaries are unity builds, so that the
# headers of GoogleTest, Eigen and PCL are parsed, and the templates the test files share are
# instantiated and optimised, once per batch instead of once per file. Batches of about half a
# target keep both cores busy. -DKDEREG_UNITY_TESTS=OFF compiles each file alone.
option(KDEREG_UNITY_TESTS "Build the test binaries as unity builds" ON)
function(kdereg_unity_tests target batch_size)
  if(KDEREG_UNITY_TESTS)
    set_target_properties(${target} PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE ${batch_size})
  endif()
endfunction()

# Where the tests find the bundled sample data.
set(KDEREG_TEST_DATA_DIR "${PROJECT_SOURCE_DIR}/data")

# In this order: the unity batches keep the two hand-eye files (which share helper names) apart.
set(_core_tests core/test_rigid_fit.cpp core/test_density.cpp core/test_estimator.cpp
  core/test_table_reader.cpp core/test_handeye.cpp core/test_fast_density.cpp
  core/test_robust_start.cpp core/test_stress.cpp core/test_handeye_target.cpp
  core/test_icp_probe.cpp core/test_random.cpp core/test_pipeline.cpp core/test_point_to_plane.cpp)
if(NOT KDEREG_BUILD_HANDEYE)
  list(REMOVE_ITEM _core_tests core/test_handeye.cpp core/test_handeye_target.cpp)
endif()
add_executable(kdereg_test_core ${_core_tests})
# src/ for the unit tests of private helpers (fixed_point.h, pass_workspace.h, random.h).
target_include_directories(kdereg_test_core PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}
                           ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(kdereg_test_core PRIVATE kdereg::core GTest::gtest_main)
if(TARGET OpenMP::OpenMP_CXX)
  # The determinism test sets the thread count.
  target_link_libraries(kdereg_test_core PRIVATE OpenMP::OpenMP_CXX)
endif()
kdereg_set_warnings(kdereg_test_core)
kdereg_unity_tests(kdereg_test_core 5)
gtest_discover_tests(kdereg_test_core DISCOVERY_TIMEOUT 60)

if(KDEREG_BUILD_PCL)
  add_executable(kdereg_test_pcl pcl/test_plugin.cpp pcl/test_icp.cpp pcl/test_sample_consensus.cpp
    pcl/test_custom_point.cpp pcl/test_pcl_icp.cpp pcl/test_icp_kde.cpp
    pcl/test_correspondence_rejection_kde.cpp pcl/test_point_to_plane_kde.cpp)
  target_include_directories(kdereg_test_pcl PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(kdereg_test_pcl PRIVATE KDEREG_TEST_DATA_DIR="${KDEREG_TEST_DATA_DIR}")
  target_link_libraries(kdereg_test_pcl PRIVATE kdereg::pcl GTest::gtest_main)
  # Grouped, not batched: the files that name their own cloud type (PointXYZ, PointNormal) go to
  # different units, and the custom point type's file stays alone (it defines PCL_NO_PRECOMPILE
  # before its first PCL header).
  if(KDEREG_UNITY_TESTS)
    set_target_properties(kdereg_test_pcl PROPERTIES UNITY_BUILD ON UNITY_BUILD_MODE GROUP)
    set_source_files_properties(pcl/test_plugin.cpp pcl/test_sample_consensus.cpp
                                PROPERTIES UNITY_GROUP pcl_estimator)
    set_source_files_properties(pcl/test_icp.cpp pcl/test_pcl_icp.cpp pcl/test_icp_kde.cpp
                                pcl/test_correspondence_rejection_kde.cpp
                                PROPERTIES UNITY_GROUP pcl_icp)
  endif()
  gtest_discover_tests(kdereg_test_pcl DISCOVERY_TIMEOUT 60)

  # Concurrency (also built alone under ThreadSanitizer by scripts/sanitize.sh).
  add_executable(kdereg_test_threads threads/test_threads.cpp)
  target_include_directories(kdereg_test_threads PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(kdereg_test_threads PRIVATE kdereg::pcl GTest::gtest_main)
  gtest_discover_tests(kdereg_test_threads DISCOVERY_TIMEOUT 60)
endif()

# kdereg_handeye / kdereg_simulate run as built, on data/ and on broken files.
if(KDEREG_BUILD_APPS AND KDEREG_BUILD_PCL)
  find_package(yaml-cpp REQUIRED)
  find_package(nlohmann_json 3 REQUIRED)
  add_executable(kdereg_test_handeye_app apps/test_handeye_app.cpp apps/test_handeye_presets.cpp)
  target_include_directories(kdereg_test_handeye_app PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(kdereg_test_handeye_app PRIVATE
    KDEREG_TEST_DATA_DIR="${KDEREG_TEST_DATA_DIR}"
    KDEREG_HANDEYE_EXE="$<TARGET_FILE:kdereg_handeye>"
    KDEREG_SIMULATE_EXE="$<TARGET_FILE:kdereg_simulate>")
  target_link_libraries(kdereg_test_handeye_app PRIVATE kdereg::core yaml-cpp
                        nlohmann_json::nlohmann_json GTest::gtest_main)
  add_dependencies(kdereg_test_handeye_app kdereg_handeye kdereg_simulate)
  gtest_discover_tests(kdereg_test_handeye_app DISCOVERY_TIMEOUT 60)
endif()

# kdereg_icp / kdereg_estimate run as built, on data/pcl and on broken files.
if(KDEREG_BUILD_APPS AND KDEREG_BUILD_PCL)
  find_package(nlohmann_json 3 REQUIRED)
  add_executable(kdereg_test_registration_tools apps/test_registration_tools.cpp
                 apps/test_icp_tool.cpp apps/test_estimate_tool.cpp apps/test_pcd_files.cpp
                 apps/test_icp_metrics.cpp)
  target_include_directories(kdereg_test_registration_tools PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(kdereg_test_registration_tools PRIVATE
    KDEREG_TEST_DATA_DIR="${KDEREG_TEST_DATA_DIR}"
    KDEREG_ICP_EXE="$<TARGET_FILE:kdereg_icp>"
    KDEREG_ESTIMATE_EXE="$<TARGET_FILE:kdereg_estimate>"
    KDEREG_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  # kdereg_apps_cloud: the .pcd reader and writer are also tested directly (fuzz corpus, findings).
  target_link_libraries(kdereg_test_registration_tools PRIVATE kdereg_apps_cloud
                        nlohmann_json::nlohmann_json GTest::gtest_main)
  add_dependencies(kdereg_test_registration_tools kdereg_icp kdereg_estimate)
  kdereg_unity_tests(kdereg_test_registration_tools 3)
  gtest_discover_tests(kdereg_test_registration_tools DISCOVERY_TIMEOUT 60)
endif()
