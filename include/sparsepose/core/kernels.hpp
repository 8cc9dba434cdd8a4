#pragma once
// The kernel library: raw kernels on plain buffers, shared by the training ops (core/ops, nn/) and the
// per-frame runtime (runtime/pipeline.hpp). One concept per header, each with its plain `_ref` beside it
// (tests/test_core_kernels.cpp tests every kernel against its reference, on every kernel path).
#include "kernels/activation.hpp"
#include "kernels/attention.hpp"
#include "kernels/bf16.hpp"
#include "kernels/cpu.hpp"
#include "kernels/gemv.hpp"
#include "kernels/lane_sum.hpp"
#include "kernels/layer_norm.hpp"
#include "kernels/lstm_cell.hpp"
#include "kernels/packed_gemm.hpp"
#include "kernels/projected_attention.hpp"
#include "kernels/panel_kernels.hpp"
#include "kernels/softmax.hpp"
