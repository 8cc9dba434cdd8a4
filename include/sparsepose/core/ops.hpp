#pragma once
// All core ops (each header keeps forward and backward side by side).
#include "ops/binary.hpp"
#include "ops/matmul.hpp"
#include "ops/reduce.hpp"
