#pragma once
// All core ops (each header keeps forward and backward side by side).
#include "ops/binary.hpp"
#include "ops/matmul.hpp"
#include "ops/reduce.hpp"
#include "ops/elementwise.hpp"
#include "ops/unary.hpp"
#include "ops/activation.hpp"
#include "ops/softmax.hpp"
#include "ops/layer_norm.hpp"
#include "ops/shape_ops.hpp"
#include "ops/dropout.hpp"
#include "ops/index.hpp"
#include "ops/distance.hpp"
