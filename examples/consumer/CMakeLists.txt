# A tiny project that uses the *installed* sparsepose package, so packaging cannot rot.
cmake_minimum_required(VERSION 3.16)
project(sparsepose_consumer LANGUAGES CXX)
find_package(sparsepose 0.1 REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE sparsepose::sparsepose)
