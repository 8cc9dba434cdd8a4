# The C API from plain C: builds against the installed package (find_package(sparsepose)), or in the
# source tree when added from examples/CMakeLists.txt.
cmake_minimum_required(VERSION 3.16)
project(sparsepose_c_tracker LANGUAGES C)
if(NOT TARGET sparsepose::sparsepose_c)
  find_package(sparsepose 0.1 REQUIRED)
endif()
add_executable(c_tracker main.c)
set_target_properties(c_tracker PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON)
target_link_libraries(c_tracker PRIVATE sparsepose::sparsepose_c m)
# A recorded device CSV through the C API: the reference output of the C# program (examples/csharp).
add_executable(c_track_csv track_csv.c)
set_target_properties(c_track_csv PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON)
target_link_libraries(c_track_csv PRIVATE sparsepose::sparsepose_c m)
