# The thesis stages written directly against PCL, as the speed peer of benchmarks/chain.py.
cmake_minimum_required(VERSION 3.16)
project(tofnav_pcl_peer CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

# pkg-config rather than find_package(PCL): Debian's PCLConfig.cmake also looks up VTK, whose
# configuration fails without MPI's CMake targets, although none of these modules needs VTK.
find_package(PkgConfig REQUIRED)
pkg_check_modules(PCL REQUIRED IMPORTED_TARGET pcl_common pcl_filters pcl_features pcl_search pcl_kdtree)

add_executable(pcl_stages pcl_stages.cpp)
target_link_libraries(pcl_stages PRIVATE PkgConfig::PCL)
