# libFuzzer targets (clang only): cmake -DCMAKE_CXX_COMPILER=clang++ -DKDEREG_BUILD_FUZZ=ON
# Run: build/fuzz/fuzz_table_reader -max_total_time=60 fuzz/corpus/table (see docs/RELIABILITY.md).
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "KDEREG_BUILD_FUZZ needs clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
endif()
foreach(target fuzz_table_reader fuzz_estimator fuzz_pose_file)
  add_executable(${target} ${target}.cpp)
  target_link_libraries(${target} PRIVATE kdereg::core)
  target_compile_options(${target} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer,address,undefined)
endforeach()
