# The C library's examples through its CMake config package:
#   cmake -S examples/capi -B build-capi -DCosimTrajectory_DIR="$(python -m cosim.capi --cmake)"
#   cmake --build build-capi && ./build-capi/figure2 && ./build-capi/line
cmake_minimum_required(VERSION 3.13)
project(cosim_trajectory_examples C CXX)
find_package(CosimTrajectory 1 REQUIRED)
add_executable(figure2 figure2.c)
target_link_libraries(figure2 PRIVATE CosimTrajectory::cosim_trajectory)
add_executable(figure2_static figure2.c)
target_link_libraries(figure2_static PRIVATE CosimTrajectory::cosim_trajectory_static)
add_executable(line line.cpp)
set_target_properties(line PROPERTIES CXX_STANDARD 11)
target_link_libraries(line PRIVATE CosimTrajectory::cosim_trajectory)
