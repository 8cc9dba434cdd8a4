// The C API (include/sparsepose/runtime/sparsepose_c.h) over runtime::Tracker. Every entry point catches
// everything: no exception crosses the boundary; failures set the thread's last error and return a status.
#include "sparsepose/runtime/sparsepose_c.h"

#include <algorithm>
#include <exception>
#include <memory>
#include <new>
#include <string>
#include <vector>

#include "sparsepose/runtime/tracker.hpp"
#include "sparsepose/runtime/tracker_batch.hpp"
#include "sparsepose/version.hpp"

struct sp_tracker {
    std::unique_ptr<sparsepose::runtime::Tracker> tracker;
};

struct sp_tracker_batch {
    std::unique_ptr<sparsepose::runtime::TrackerBatch> batch;
    std::vector<sparsepose::runtime::DevicePose> devices;  // [3 N]: the converted poses of a push
};

namespace {

thread_local std::string g_last_error;

sp_status set_error(sp_status s, const std::string& msg) {
    g_last_error = msg;
    return s;
}

// Runs f, turning exceptions into a status and the last error.
template <class F>
sp_status guarded(const char* fn, sp_status on_error, F&& f) {
    try {
        return f();
    } catch (const std::bad_alloc&) {
        return set_error(SP_ERROR_INTERNAL, std::string(fn) + ": out of memory");
    } catch (const std::exception& e) {
        return set_error(on_error, std::string(fn) + ": " + e.what());
    } catch (...) {
        return set_error(SP_ERROR_INTERNAL, std::string(fn) + ": unknown exception");
    }
}

sparsepose::runtime::DevicePose device(const sp_device_pose& d) {
    return sparsepose::runtime::DevicePose::from_quaternion(d.position, d.rotation_xyzw, d.tracked != 0);
}

// sp_tracker_options (NULL: the defaults) -> TrackerOptions; fn names the entry point in errors.
sp_status tracker_options(const sp_tracker_options* options, const std::string& fn, sparsepose::runtime::TrackerOptions& to) {
    sp_tracker_options o;
    sp_tracker_options_default(&o);
    if (options) {
        if (options->struct_size != static_cast<int32_t>(sizeof(sp_tracker_options)))
            return set_error(SP_ERROR_INVALID_ARGUMENT, fn + ": options.struct_size is " +
                                                            std::to_string(options->struct_size) + ", expected " +
                                                            std::to_string(sizeof(sp_tracker_options)) +
                                                            " (call sp_tracker_options_default first)");
        o = *options;
    }
    if (o.frame < SP_FRAME_INTERNAL || o.frame > SP_FRAME_UNITY)
        return set_error(SP_ERROR_INVALID_ARGUMENT, fn + ": options.frame " + std::to_string(o.frame) +
                                                        " is not an sp_frame (0..3)");
    if (o.offsets != SP_OFFSETS_NONE && o.offsets != SP_OFFSETS_VR_ESTIMATES)
        return set_error(SP_ERROR_INVALID_ARGUMENT, fn + ": options.offsets " + std::to_string(o.offsets) +
                                                        " is not an sp_offsets (0 or 1)");
    if (o.precision != SP_PRECISION_FP32 && o.precision != SP_PRECISION_BF16)
        return set_error(SP_ERROR_INVALID_ARGUMENT, fn + ": options.precision " + std::to_string(o.precision) +
                                                        " is not an sp_precision (0 = fp32, 1 = bf16)");
    if (o.precision == SP_PRECISION_BF16) {
        try {
            sparsepose::kernels::require_bf16(sparsepose::kernels::kernel_path(), fn + ": options.precision");
        } catch (const sparsepose::Error& e) {
            return set_error(SP_ERROR_INVALID_ARGUMENT, e.what());
        }
        to.precision = sparsepose::kernels::Precision::bf16;
    }
    to.frame = static_cast<sparsepose::runtime::Frame>(o.frame);
    to.offsets = o.offsets == SP_OFFSETS_VR_ESTIMATES ? sparsepose::runtime::DeviceOffsets::vr_estimates()
                                                      : sparsepose::runtime::DeviceOffsets::none();
    to.calibration.floor_height = o.floor_height;
    to.calibration.user_height = o.user_height;
    to.limits.max_jump_m = o.max_jump_m;
    to.limits.hold_seconds = o.hold_seconds;
    to.limits.quaternion_tolerance = o.quaternion_tolerance;
    to.limits.max_gap_seconds = o.max_gap_seconds;
    return SP_OK;
}

// Copies a pose into the caller's arrays (any may be NULL) and info; SP_NO_POSE before the first pose.
sp_status copy_pose(const sparsepose::runtime::BodyPose& p, const std::string& fn, double* local_xyzw, double* local_matrices,
                    double* global_positions, double* global_xyzw, double* root_translation, sp_pose_info* info) {
    if (info) {
        *info = sp_pose_info{};
        info->time = p.time;
        info->frames_seen = p.frames_seen;
        info->valid = p.valid;
        info->cold_start = p.cold_start;
        info->time_rejected = p.time_rejected;
        info->model_frames_run = p.model_frames_run;
        for (int k = 0; k < 3; ++k) {
            info->input_status[k] = static_cast<int32_t>(p.inputs[k].status);
            info->input_reasons[k] = p.inputs[k].reasons;
        }
    }
    if (!p.valid) return set_error(SP_NO_POSE, fn + ": no pose yet (the head has not been tracked)");
    const int J = SP_NUM_JOINTS;
    if (local_xyzw) std::copy(&p.local_quaternions[0][0], &p.local_quaternions[0][0] + 4 * J, local_xyzw);
    if (local_matrices) std::copy(&p.local_rotations[0][0], &p.local_rotations[0][0] + 9 * J, local_matrices);
    if (global_positions) std::copy(&p.global_positions[0][0], &p.global_positions[0][0] + 3 * J, global_positions);
    if (global_xyzw) std::copy(&p.global_quaternions[0][0], &p.global_quaternions[0][0] + 4 * J, global_xyzw);
    if (root_translation) std::copy(p.root_translation, p.root_translation + 3, root_translation);
    return SP_OK;
}

}  // namespace

extern "C" {

SPARSEPOSE_C_API const char* SPARSEPOSE_C_CALL sp_version(void) { return sparsepose::version_string(); }

SPARSEPOSE_C_API const char* SPARSEPOSE_C_CALL sp_last_error(void) { return g_last_error.c_str(); }

SPARSEPOSE_C_API void SPARSEPOSE_C_CALL sp_tracker_options_default(sp_tracker_options* o) {
    if (!o) return;
    const sparsepose::runtime::TrackerOptions d;
    *o = sp_tracker_options{};
    o->struct_size = static_cast<int32_t>(sizeof(sp_tracker_options));
    o->frame = SP_FRAME_INTERNAL;
    o->offsets = SP_OFFSETS_NONE;
    o->floor_height = d.calibration.floor_height;
    o->user_height = d.calibration.user_height;
    o->max_jump_m = d.limits.max_jump_m;
    o->hold_seconds = d.limits.hold_seconds;
    o->quaternion_tolerance = d.limits.quaternion_tolerance;
    o->max_gap_seconds = d.limits.max_gap_seconds;
}

SPARSEPOSE_C_API sp_tracker* SPARSEPOSE_C_CALL sp_tracker_create(const char* model_path, const sp_tracker_options* options) {
    sp_tracker* out = nullptr;
    guarded("sp_tracker_create", SP_ERROR_MODEL, [&]() -> sp_status {
        if (!model_path) return set_error(SP_ERROR_INVALID_ARGUMENT, "sp_tracker_create: model_path is NULL");
        sparsepose::runtime::TrackerOptions to;
        const sp_status st = tracker_options(options, "sp_tracker_create", to);
        if (st != SP_OK) return st;
        auto h = std::make_unique<sp_tracker>();
        h->tracker = std::make_unique<sparsepose::runtime::Tracker>(std::string(model_path), to);
        out = h.release();
        return SP_OK;
    });
    return out;
}

SPARSEPOSE_C_API void SPARSEPOSE_C_CALL sp_tracker_destroy(sp_tracker* tracker) { delete tracker; }

SPARSEPOSE_C_API sp_status SPARSEPOSE_C_CALL sp_tracker_reset(sp_tracker* tracker) {
    return guarded("sp_tracker_reset", SP_ERROR_INTERNAL, [&]() -> sp_status {
        if (!tracker) return set_error(SP_ERROR_INVALID_ARGUMENT, "sp_tracker_reset: tracker is NULL");
        tracker->tracker->reset();
        return SP_OK;
    });
}

SPARSEPOSE_C_API sp_status SPARSEPOSE_C_CALL sp_tracker_push(sp_tracker* tracker, double t, const sp_device_pose* head,
                                                             const sp_device_pose* left, const sp_device_pose* right) {
    return guarded("sp_tracker_push", SP_ERROR_INTERNAL, [&]() -> sp_status {
        if (!tracker) return set_error(SP_ERROR_INVALID_ARGUMENT, "sp_tracker_push: tracker is NULL");
        if (!head || !left || !right)
            return set_error(SP_ERROR_INVALID_ARGUMENT, std::string("sp_tracker_push: the ") +
                                                            (!head ? "head" : !left ? "left" : "right") + " pose is NULL");
        tracker->tracker->push(t, device(*head), device(*left), device(*right));
        return SP_OK;
    });
}

SPARSEPOSE_C_API sp_status SPARSEPOSE_C_CALL sp_tracker_get_pose(const sp_tracker* tracker, double* local_xyzw,
                                                                 double* local_matrices, double* global_positions,
                                                                 double* global_xyzw, double* root_translation,
                                                                 sp_pose_info* info) {
    return guarded("sp_tracker_get_pose", SP_ERROR_INTERNAL, [&]() -> sp_status {
        if (!tracker) return set_error(SP_ERROR_INVALID_ARGUMENT, "sp_tracker_get_pose: tracker is NULL");
        return copy_pose(tracker->tracker->pose(), "sp_tracker_get_pose", local_xyzw, local_matrices, global_positions,
                         global_xyzw, root_translation, info);
    });
}

SPARSEPOSE_C_API sp_status SPARSEPOSE_C_CALL sp_tracker_get_warnings(const sp_tracker* tracker, uint32_t* warnings) {
    return guarded("sp_tracker_get_warnings", SP_ERROR_INTERNAL, [&]() -> sp_status {
        if (!tracker || !warnings)
            return set_error(SP_ERROR_INVALID_ARGUMENT, std::string("sp_tracker_get_warnings: ") + (!tracker ? "tracker" : "warnings") + " is NULL");
        *warnings = tracker->tracker->pose().warnings;
        return SP_OK;
    });
}

SPARSEPOSE_C_API void SPARSEPOSE_C_CALL sp_calibration_options_default(sp_calibration_options* o) {
    if (!o) return;
    const sparsepose::runtime::CalibrationOptions d;
    *o = sp_calibration_options{};
    o->struct_size = static_cast<int32_t>(sizeof(sp_calibration_options));
    o->floor_known = d.floor_known ? 1 : 0;
    o->floor_height = d.floor_height;
    o->min_seconds = d.min_seconds;
}

SPARSEPOSE_C_API sp_status SPARSEPOSE_C_CALL sp_tracker_calibrate(sp_tracker* tracker, int32_t count, const double* times,
                                                                  const sp_device_pose* heads, const sp_device_pose* lefts,
                                                                  const sp_device_pose* rights,
                                                                  const sp_calibration_options* options,
                                                                  sp_calibration_result* result) {
    // A bad stream (moving user, wrong pose, too short) is the caller's input: SP_ERROR_INVALID_ARGUMENT.
    return guarded("sp_tracker_calibrate", SP_ERROR_INVALID_ARGUMENT, [&]() -> sp_status {
        if (!tracker) return set_error(SP_ERROR_INVALID_ARGUMENT, "sp_tracker_calibrate: tracker is NULL");
        if (count < 0) return set_error(SP_ERROR_INVALID_ARGUMENT, "sp_tracker_calibrate: count is negative");
        if (count > 0 && (!times || !heads || !lefts || !rights))
            return set_error(SP_ERROR_INVALID_ARGUMENT, std::string("sp_tracker_calibrate: ") +
                                                            (!times ? "times" : !heads ? "heads" : !lefts ? "lefts" : "rights") + " is NULL");
        sparsepose::runtime::CalibrationOptions co;
        if (options) {
            if (options->struct_size != static_cast<int32_t>(sizeof(sp_calibration_options)))
                return set_error(SP_ERROR_INVALID_ARGUMENT, "sp_tracker_calibrate: options.struct_size is " +
                                                                std::to_string(options->struct_size) + ", expected " +
                                                                std::to_string(sizeof(sp_calibration_options)) +
                                                                " (call sp_calibration_options_default first)");
            co.floor_known = options->floor_known != 0;
            co.floor_height = options->floor_height;
            co.min_seconds = options->min_seconds;
        }
        std::vector<sparsepose::runtime::DeviceSample> s(static_cast<size_t>(count));
        for (int32_t i = 0; i < count; ++i) {
            auto& x = s[static_cast<size_t>(i)];
            x.t = times[i];
            x.device[0] = device(heads[i]);
            x.device[1] = device(lefts[i]);
            x.device[2] = device(rights[i]);
        }
        const sparsepose::runtime::CalibrationResult r = tracker->tracker->calibrate(s, co);
        if (result) {
            *result = sp_calibration_result{};
            result->floor_height = r.calibration.floor_height;
            result->user_height = r.calibration.user_height;
            std::copy(r.offsets.left.rotation_xyzw, r.offsets.left.rotation_xyzw + 4, result->left_rotation_xyzw);
            std::copy(r.offsets.right.rotation_xyzw, r.offsets.right.rotation_xyzw + 4, result->right_rotation_xyzw);
            result->position_spread_m = r.position_spread_m;
        }
        return SP_OK;
    });
}


SPARSEPOSE_C_API sp_tracker_batch* SPARSEPOSE_C_CALL sp_tracker_batch_create(const char* model_path, int32_t streams,
                                                                             const sp_tracker_options* options) {
    sp_tracker_batch* out = nullptr;
    guarded("sp_tracker_batch_create", SP_ERROR_MODEL, [&]() -> sp_status {
        if (!model_path) return set_error(SP_ERROR_INVALID_ARGUMENT, "sp_tracker_batch_create: model_path is NULL");
        if (streams < 1 || streams > 4096)
            return set_error(SP_ERROR_INVALID_ARGUMENT, "sp_tracker_batch_create: streams must be in 1 .. 4096, got " +
                                                            std::to_string(streams));
        sparsepose::runtime::TrackerOptions to;
        const sp_status st = tracker_options(options, "sp_tracker_batch_create", to);
        if (st != SP_OK) return st;
        auto h = std::make_unique<sp_tracker_batch>();
        h->batch = std::make_unique<sparsepose::runtime::TrackerBatch>(std::string(model_path), streams, to);
        h->devices.resize(static_cast<size_t>(3 * streams));
        out = h.release();
        return SP_OK;
    });
    return out;
}

SPARSEPOSE_C_API void SPARSEPOSE_C_CALL sp_tracker_batch_destroy(sp_tracker_batch* batch) { delete batch; }

SPARSEPOSE_C_API int32_t SPARSEPOSE_C_CALL sp_tracker_batch_streams(const sp_tracker_batch* batch) {
    return batch ? static_cast<int32_t>(batch->batch->streams()) : 0;
}

SPARSEPOSE_C_API sp_status SPARSEPOSE_C_CALL sp_tracker_batch_push(sp_tracker_batch* batch, const double* times,
                                                                   const sp_device_pose* heads, const sp_device_pose* lefts,
                                                                   const sp_device_pose* rights) {
    return guarded("sp_tracker_batch_push", SP_ERROR_INTERNAL, [&]() -> sp_status {
        if (!batch) return set_error(SP_ERROR_INVALID_ARGUMENT, "sp_tracker_batch_push: batch is NULL");
        if (!times || !heads || !lefts || !rights)
            return set_error(SP_ERROR_INVALID_ARGUMENT, std::string("sp_tracker_batch_push: ") +
                                                            (!times ? "times" : !heads ? "heads" : !lefts ? "lefts" : "rights") +
                                                            " is NULL");
        const size_t N = static_cast<size_t>(batch->batch->streams());
        sparsepose::runtime::DevicePose* d = batch->devices.data();
        for (size_t n = 0; n < N; ++n) {
            d[n] = device(heads[n]);
            d[N + n] = device(lefts[n]);
            d[2 * N + n] = device(rights[n]);
        }
        batch->batch->push(times, d, d + N, d + 2 * N);
        return SP_OK;
    });
}

SPARSEPOSE_C_API sp_status SPARSEPOSE_C_CALL sp_tracker_batch_get_pose(const sp_tracker_batch* batch, int32_t stream,
                                                                       double* local_xyzw, double* local_matrices,
                                                                       double* global_positions, double* global_xyzw,
                                                                       double* root_translation, sp_pose_info* info) {
    return guarded("sp_tracker_batch_get_pose", SP_ERROR_INTERNAL, [&]() -> sp_status {
        if (!batch) return set_error(SP_ERROR_INVALID_ARGUMENT, "sp_tracker_batch_get_pose: batch is NULL");
        if (stream < 0 || stream >= batch->batch->streams())
            return set_error(SP_ERROR_INVALID_ARGUMENT, "sp_tracker_batch_get_pose: stream " + std::to_string(stream) +
                                                            " is not in 0 .. " + std::to_string(batch->batch->streams() - 1));
        return copy_pose(batch->batch->pose(stream), "sp_tracker_batch_get_pose", local_xyzw, local_matrices,
                         global_positions, global_xyzw, root_translation, info);
    });
}

SPARSEPOSE_C_API sp_status SPARSEPOSE_C_CALL sp_tracker_batch_reset(sp_tracker_batch* batch, int32_t stream) {
    return guarded("sp_tracker_batch_reset", SP_ERROR_INTERNAL, [&]() -> sp_status {
        if (!batch) return set_error(SP_ERROR_INVALID_ARGUMENT, "sp_tracker_batch_reset: batch is NULL");
        const int64_t N = batch->batch->streams();
        if (stream < -1 || stream >= N)
            return set_error(SP_ERROR_INVALID_ARGUMENT, "sp_tracker_batch_reset: stream " + std::to_string(stream) +
                                                            " is not -1 (all) or in 0 .. " + std::to_string(N - 1));
        for (int64_t n = stream < 0 ? 0 : stream; n < (stream < 0 ? N : stream + 1); ++n) batch->batch->stream(n).reset();
        return SP_OK;
    });
}

}  // extern "C"
