# SPDX-License-Identifier: BSD-3-Clause
# A separate PCL application that uses kdereg from its installed package.
cmake_minimum_required(VERSION 3.16)
project(kdereg_consumer LANGUAGES C CXX)
find_package(kdereg 0.2 REQUIRED)
add_executable(icp_with_kdereg icp_with_kdereg.cpp)
target_link_libraries(icp_with_kdereg PRIVATE kdereg::pcl)
