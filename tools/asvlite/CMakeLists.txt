cmake_minimum_required(VERSION 3.13)
project(asvlite_swarm_bench CXX)

# ASVLite cpp_current is header-only: -DASVLITE_DIR=<a clone of resilient-swarms/ASVLite>.
set(ASVLITE_DIR "" CACHE PATH "a clone of resilient-swarms/ASVLite (tools/asvlite/README.md)")
if(NOT ASVLITE_DIR)
  message(FATAL_ERROR "give -DASVLITE_DIR=<a clone of resilient-swarms/ASVLite at 425dfbba with the patch applied>")
endif()
set(ASVLITE_INCLUDE "${ASVLITE_DIR}/cpp_current/include")
find_package(Eigen3 REQUIRED NO_MODULE)

add_executable(swarm_bench swarm_bench.cpp)
target_include_directories(swarm_bench PRIVATE ${ASVLITE_INCLUDE})
set_property(TARGET swarm_bench PROPERTY CXX_STANDARD 20)   # same as upstream CMakeLists
set_property(TARGET swarm_bench PROPERTY CXX_STANDARD_REQUIRED ON)
target_link_libraries(swarm_bench PRIVATE Eigen3::Eigen)
