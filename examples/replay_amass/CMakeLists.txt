# Replays an AMASS file through runtime::Tracker and prints the per-frame latency (p50 / p90).
cmake_minimum_required(VERSION 3.16)
project(sparsepose_replay_amass LANGUAGES CXX)
if(NOT TARGET sparsepose::sparsepose)
  find_package(sparsepose 0.1 REQUIRED)
endif()
add_executable(replay_amass main.cpp)
target_link_libraries(replay_amass PRIVATE sparsepose::sparsepose)
