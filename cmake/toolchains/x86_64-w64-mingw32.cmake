# Cross-compiling the C library and the C examples for 64-bit Windows with Debian's MinGW-w64 (package
# g++-mingw-w64-x86-64-posix: the posix thread model, which std::thread and OpenMP need):
#   cmake -S . -B build-win64 -DCMAKE_TOOLCHAIN_FILE=cmake/toolchains/x86_64-w64-mingw32.cmake
#   cmake --build build-win64 --target sparsepose_c c_tracker c_track_csv
# scripts/cross.sh does this (and checks the DLL's exports against the C# declarations).
set(CMAKE_SYSTEM_NAME Windows)
set(CMAKE_SYSTEM_PROCESSOR x86_64)
set(CMAKE_C_COMPILER x86_64-w64-mingw32-gcc-posix)
set(CMAKE_CXX_COMPILER x86_64-w64-mingw32-g++-posix)
set(CMAKE_RC_COMPILER x86_64-w64-mingw32-windres)
set(SPARSEPOSE_CROSS_TRIPLE x86_64-w64-mingw32)
include(${CMAKE_CURRENT_LIST_DIR}/header_only_deps.cmake)
# OpenMP's static library, so that sparsepose_c.dll (linked with -static, CMakeLists.txt) carries it
# instead of importing libgomp-1.dll.
execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=libgomp.a OUTPUT_VARIABLE _sp_gomp
                OUTPUT_STRIP_TRAILING_WHITESPACE)
set(OpenMP_gomp_LIBRARY "${_sp_gomp}" CACHE FILEPATH "OpenMP runtime (static)")
