# SPDX-License-Identifier: BSD-3-Clause
# Shared helpers of the command-line tools (atomic output files).
add_library(kdereg_apps_common STATIC common/output_file.cpp)
target_include_directories(kdereg_apps_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/common)
target_link_libraries(kdereg_apps_common PUBLIC kdereg::core)
kdereg_set_warnings(kdereg_apps_common)

# ---------------------------------------------------------------- registration tools
# Option parsing, exit codes, matrices and JSON (no PCL), shared by every tool.
find_package(Boost REQUIRED COMPONENTS program_options)
find_package(nlohmann_json 3 REQUIRED)
target_sources(kdereg_apps_common PRIVATE common/cli.cpp common/estimator_options.cpp)
target_link_libraries(kdereg_apps_common PUBLIC Boost::program_options nlohmann_json::nlohmann_json)

if(KDEREG_BUILD_PCL)
  # .pcd reading and writing for any point type with x y z.
  add_library(kdereg_apps_cloud STATIC common/cloud_io.cpp)
  target_link_libraries(kdereg_apps_cloud PUBLIC kdereg_apps_common kdereg::pcl)
  kdereg_set_warnings(kdereg_apps_cloud)

  foreach(tool kdereg_icp kdereg_estimate)
    add_executable(${tool} ${tool}.cpp)
    target_link_libraries(${tool} PRIVATE kdereg_apps_cloud)
    kdereg_set_warnings(${tool})
    install(TARGETS ${tool} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  endforeach()
  # kdereg_icp's ICP runs (every metric) and its clouds with normals.
  target_sources(kdereg_icp PRIVATE kdereg_icp_align.cpp kdereg_icp_clouds.cpp)
endif()

# ---------------------------------------------------------------- hand-eye calibration
if(KDEREG_BUILD_PCL)
  find_package(yaml-cpp REQUIRED)
  # kdereg_handeye.cpp runs the tool; its command line, inputs, calibration, summary and output
  # files are the handeye_*.cpp beside it.
  add_executable(kdereg_handeye kdereg_handeye.cpp handeye_options.cpp handeye_input.cpp
                                handeye_evaluation.cpp handeye_summary.cpp handeye_outputs.cpp
                                common/ros_calibration.cpp)
  target_link_libraries(kdereg_handeye PRIVATE kdereg_apps_cloud yaml-cpp)
  kdereg_set_warnings(kdereg_handeye)
  # One unit: the files share their headers (Eigen, nlohmann/json, yaml-cpp, the core's), which a
  # build of seven units parsed seven times (25 s of CPU against 12 s in one, Release).
  set_target_properties(kdereg_handeye PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 0)
  add_executable(kdereg_simulate kdereg_simulate.cpp)
  target_link_libraries(kdereg_simulate PRIVATE kdereg_apps_common)
  kdereg_set_warnings(kdereg_simulate)
  install(TARGETS kdereg_handeye kdereg_simulate RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()
