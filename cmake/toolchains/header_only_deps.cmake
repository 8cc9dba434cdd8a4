# Shared by the cross toolchain files. Libraries and programs come from the target's own tree only, but
# our two header-only dependencies, Eigen and nlohmann-json, are the build machine's Debian packages: their
# CMake package files are found there (PACKAGE BOTH). nlohmann-json's include directory is /usr/include,
# which must never come before the cross compiler's own C library headers: CMake is told it is an implicit
# directory (so it is not passed as -isystem) and the compiler searches it last (-idirafter).
set(CMAKE_FIND_ROOT_PATH /usr/${SPARSEPOSE_CROSS_TRIPLE})
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE BOTH)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE BOTH)
set(CMAKE_C_FLAGS_INIT "-idirafter /usr/include")
set(CMAKE_CXX_FLAGS_INIT "-idirafter /usr/include")
set(CMAKE_CXX_IMPLICIT_INCLUDE_DIRECTORIES /usr/include)
set(CMAKE_C_IMPLICIT_INCLUDE_DIRECTORIES /usr/include)
