# A minimal C++ streaming loop over runtime::Tracker (header-only: links sparsepose::sparsepose).
cmake_minimum_required(VERSION 3.16)
project(sparsepose_cpp_stream LANGUAGES CXX)
if(NOT TARGET sparsepose::sparsepose)
  find_package(sparsepose 0.1 REQUIRED)
endif()
add_executable(cpp_stream main.cpp)
target_link_libraries(cpp_stream PRIVATE sparsepose::sparsepose)
