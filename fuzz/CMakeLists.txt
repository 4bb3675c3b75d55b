# SPDX-License-Identifier: BSD-3-Clause
# libFuzzer targets (clang only): cmake -DCMAKE_CXX_COMPILER=clang++ -DKDEREG_BUILD_FUZZ=ON
# Run: build/fuzz/fuzz_table_reader -max_total_time=60 fuzz/corpus/table_reader (docs/RELIABILITY.md);
# scripts/sanitize.sh builds and runs every target for a bounded time in CI.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "KDEREG_BUILD_FUZZ needs clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
endif()
foreach(target fuzz_table_reader fuzz_estimator fuzz_pose_file)
  add_executable(${target} ${target}.cpp)
  target_link_libraries(${target} PRIVATE kdereg::core)
  target_compile_options(${target} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer,address,undefined)
endforeach()

# .pcd loading as the tools do it (needs PCL; built from the tools' own source files).
if(KDEREG_BUILD_PCL)
  find_package(nlohmann_json 3 REQUIRED)
  add_executable(fuzz_pcd fuzz_pcd.cpp ../apps/common/cloud_io.cpp ../apps/common/output_file.cpp)
  target_include_directories(fuzz_pcd PRIVATE ../apps/common)
  target_link_libraries(fuzz_pcd PRIVATE kdereg::core nlohmann_json::nlohmann_json ${PCL_LIBRARIES})
  target_compile_options(fuzz_pcd PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(fuzz_pcd PRIVATE -fsanitize=fuzzer,address,undefined)
endif()
