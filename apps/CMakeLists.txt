# Shared helpers of the command-line tools (atomic output files).
add_library(kdereg_apps_common STATIC common/output_file.cpp)
target_include_directories(kdereg_apps_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/common)
target_link_libraries(kdereg_apps_common PUBLIC kdereg::core)
kdereg_set_warnings(kdereg_apps_common)
