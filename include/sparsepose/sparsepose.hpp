#pragma once
// sparsepose: full-body motion reconstruction from a VR headset and two controllers.
// The umbrella header: includes the whole library.
#if __cplusplus < 201703L && !(defined(_MSVC_LANG) && _MSVC_LANG >= 201703L)
#error "sparsepose needs C++17 or newer"
#endif
#include <Eigen/Core>
#if !EIGEN_VERSION_AT_LEAST(3, 4, 0)
#error "sparsepose needs Eigen 3.4 or newer"
#endif

#include "version.hpp"
#include "core/error.hpp"
#include "core/shape.hpp"
#include "core/tensor.hpp"
#include "core/parallel.hpp"
#include "core/rng.hpp"
#include "core/gemm.hpp"
#include "core/tape.hpp"
#include "core/ops.hpp"
#include "core/gradcheck.hpp"
#include "core/init.hpp"
#include "body/rotations.hpp"
#include "body/rotation_ops.hpp"
#include "body/skeleton.hpp"
#include "body/forward_kinematics.hpp"
#include "data/sparse_signals.hpp"
#include "io/safetensors.hpp"
#include "io/weights.hpp"
#include "body/euler.hpp"
#include "io/bvh_writer.hpp"
#include "io/bvh_reader.hpp"
#include "io/pose_stream.hpp"
#include "io/viewer_motion.hpp"
#include "io/html_viewer.hpp"
#include "optim/adam.hpp"
#include "optim/lr_schedule.hpp"
#include "optim/clip_grad.hpp"
#include "eval/metrics.hpp"
#include "model/config.hpp"
#include "model/losses.hpp"
#include "model/clip_targets.hpp"
#include "model/model_io.hpp"
#include "model/ablations.hpp"
#include "runtime/coordinates.hpp"
#include "runtime/calibration.hpp"
#include "runtime/tracker.hpp"
#include "runtime/device_recording.hpp"
