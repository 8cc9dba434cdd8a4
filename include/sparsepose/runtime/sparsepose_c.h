/* sparsepose C API (C99): the streaming tracker (runtime/tracker.hpp) behind an opaque handle, for
 * engines and languages that cannot use the C++ headers (Unity / C# through P/Invoke, Unreal, Python ctypes).
 * Library: sparsepose_c (CMake: find_package(sparsepose) then target_link_libraries(x sparsepose::sparsepose_c)).
 * docs/c_api.md documents every struct's byte layout and the C# declarations.
 *
 *   sp_tracker_options o;
 *   sp_tracker_options_default(&o);
 *   o.frame = SP_FRAME_OPENXR;
 *   sp_tracker* t = sp_tracker_create("model.safetensors", &o);
 *   if (!t) fprintf(stderr, "%s\n", sp_last_error());
 *   sp_tracker_push(t, time_s, &head, &left, &right);            (once per frame)
 *   sp_tracker_get_pose(t, local_quats, NULL, positions, NULL, root, &info);
 *   sp_tracker_destroy(t);
 *
 * Conventions: meters, seconds; quaternions [x, y, z, w]; matrices row-major 3x3; joint order SMPL (22
 * joints: pelvis ... right_wrist, docs/tracker.md); all poses in the frame chosen at creation.
 * Errors: every function returns an sp_status (SP_OK = 0); the message of the last failure on the calling
 * thread is sp_last_error(). No C++ exception crosses this boundary. A handle may be used from one thread
 * at a time; different handles are independent.
 */
#ifndef SPARSEPOSE_C_H
#define SPARSEPOSE_C_H

#include <stdint.h>

#if defined(_WIN32)
#if defined(SPARSEPOSE_C_BUILD)
#define SPARSEPOSE_C_API __declspec(dllexport)
#else
#define SPARSEPOSE_C_API __declspec(dllimport)
#endif
#define SPARSEPOSE_C_CALL __cdecl
#else
#define SPARSEPOSE_C_API __attribute__((visibility("default")))
#define SPARSEPOSE_C_CALL
#endif

#ifdef __cplusplus
extern "C" {
#endif

#define SP_NUM_JOINTS 22

typedef enum sp_status {
    SP_OK = 0,
    SP_ERROR_INVALID_ARGUMENT = 1, /* a null handle / pointer, a bad option value */
    SP_ERROR_MODEL = 2,            /* the model file could not be loaded */
    SP_ERROR_INTERNAL = 3,         /* anything else (see sp_last_error) */
    SP_NO_POSE = 4                 /* sp_tracker_get_pose before any pose exists (the head was never seen) */
} sp_status;

typedef enum sp_frame { SP_FRAME_INTERNAL = 0, SP_FRAME_AMASS = 1, SP_FRAME_OPENXR = 2, SP_FRAME_UNITY = 3 } sp_frame;

typedef enum sp_offsets { SP_OFFSETS_NONE = 0, SP_OFFSETS_VR_ESTIMATES = 1 } sp_offsets;

/* SP_PRECISION_BF16: weight products in bfloat16 with float32 sums (docs/tracker.md gives the accuracy);
 * needs a CPU with AVX512_BF16, else sp_tracker_create fails with SP_ERROR_INVALID_ARGUMENT. */
typedef enum sp_precision { SP_PRECISION_FP32 = 0, SP_PRECISION_BF16 = 1 } sp_precision;

/* What became of a device sample (runtime::InputStatus). */
typedef enum sp_input_status {
    SP_INPUT_USED = 0,
    SP_INPUT_HELD = 1,
    SP_INPUT_HELD_RELATIVE = 2,
    SP_INPUT_DEFAULT_POSE = 3,
    SP_INPUT_MISSING = 4
} sp_input_status;

/* Reason bits of a rejected sample. */
#define SP_REASON_NOT_TRACKED 1u
#define SP_REASON_NON_FINITE 2u
#define SP_REASON_BAD_ROTATION 4u
#define SP_REASON_JUMP 8u

/* 64 bytes. */
typedef struct sp_device_pose {
    double position[3];      /* offset 0 */
    double rotation_xyzw[4]; /* offset 24: unit quaternion [x, y, z, w] */
    int32_t tracked;         /* offset 56: 0 = not tracked (the sample is ignored and the device held) */
    int32_t reserved;        /* offset 60: set to 0 */
} sp_device_pose;

/* 64 bytes. Fill with sp_tracker_options_default first. */
typedef struct sp_tracker_options {
    int32_t struct_size;          /* offset 0: sizeof(sp_tracker_options), checked */
    int32_t frame;                /* offset 4: sp_frame */
    int32_t offsets;              /* offset 8: sp_offsets (device-to-joint offsets) */
    int32_t precision;            /* offset 12: sp_precision of the model's weight products (default SP_PRECISION_FP32) */
    double floor_height;          /* offset 16: up-coordinate of the floor in the caller's frame (m) */
    double user_height;           /* offset 24: m; 0 = the model's body (no scaling) */
    double max_jump_m;            /* offset 32: m per 1/30 s (the limit scales with the time since the last good sample) */
    double hold_seconds;          /* offset 40 */
    double quaternion_tolerance;  /* offset 48 */
    double max_gap_seconds;       /* offset 56 */
} sp_tracker_options;

/* 56 bytes. */
typedef struct sp_pose_info {
    double time;                /* offset 0: seconds, the 30 fps tick of the pose */
    int64_t frames_seen;        /* offset 8: model frames since creation / reset */
    int32_t valid;              /* offset 16 */
    int32_t cold_start;         /* offset 20: fewer frames than the model's window so far */
    int32_t time_rejected;      /* offset 24: the last push's timestamp was rejected */
    int32_t model_frames_run;   /* offset 28: model frames run by the last push */
    int32_t input_status[3];    /* offset 32: sp_input_status of head, left, right */
    uint32_t input_reasons[3];  /* offset 44: SP_REASON_* bits */
} sp_pose_info;

typedef struct sp_tracker sp_tracker;

SPARSEPOSE_C_API const char* SPARSEPOSE_C_CALL sp_version(void);
/* Message of the last failed call on this thread ("" if none). Valid until the next failing call. */
SPARSEPOSE_C_API const char* SPARSEPOSE_C_CALL sp_last_error(void);

SPARSEPOSE_C_API void SPARSEPOSE_C_CALL sp_tracker_options_default(sp_tracker_options* options);

/* NULL on failure (sp_last_error says why). options may be NULL (defaults). */
SPARSEPOSE_C_API sp_tracker* SPARSEPOSE_C_CALL sp_tracker_create(const char* model_path, const sp_tracker_options* options);
SPARSEPOSE_C_API void SPARSEPOSE_C_CALL sp_tracker_destroy(sp_tracker* tracker); /* NULL is fine */
SPARSEPOSE_C_API sp_status SPARSEPOSE_C_CALL sp_tracker_reset(sp_tracker* tracker);

/* One frame: t in seconds (strictly increasing), the three device poses. A rejected timestamp is not an
 * error (SP_OK; info.time_rejected says so). */
SPARSEPOSE_C_API sp_status SPARSEPOSE_C_CALL sp_tracker_push(sp_tracker* tracker, double t, const sp_device_pose* head,
                                                             const sp_device_pose* left, const sp_device_pose* right);

/* Copies the newest pose into caller-owned arrays; any pointer may be NULL (not written).
 *   local_xyzw [22 * 4]  local joint rotations (joint 0: root orientation in the world)
 *   local_matrices [22 * 9], global_positions [22 * 3], global_xyzw [22 * 4], root_translation [3] (pelvis)
 * Returns SP_NO_POSE (arrays untouched, info filled) until a pose exists. */
SPARSEPOSE_C_API sp_status SPARSEPOSE_C_CALL sp_tracker_get_pose(const sp_tracker* tracker, double* local_xyzw,
                                                                 double* local_matrices, double* global_positions,
                                                                 double* global_xyzw, double* root_translation,
                                                                 sp_pose_info* info);

/* Warning bits of the last push (runtime::TrackerWarning; the input looks wrong though it is used). */
#define SP_WARNING_LOW_PUSH_RATE 1u   /* pushes more than 0.1 s apart (below 10 Hz) */
#define SP_WARNING_HEAD_BELOW_FLOOR 2u /* the head below the floor for over 0.25 s: floor height or frame wrong */
#define SP_WARNING_HEAD_TILTED 4u      /* the head over 60 degrees from upright for over 2 s: frame / axes wrong? */
#define SP_WARNING_HEAD_JUMPS 8u       /* most of the head's samples in a second rejected as jumps: teleports / units? */

/* The warnings of the last push (SP_WARNING_* bits; 0 = none) into *warnings. */
SPARSEPOSE_C_API sp_status SPARSEPOSE_C_CALL sp_tracker_get_warnings(const sp_tracker* tracker, uint32_t* warnings);

/* 24 bytes. Fill with sp_calibration_options_default first. */
typedef struct sp_calibration_options {
    int32_t struct_size;  /* offset 0: sizeof(sp_calibration_options), checked */
    int32_t floor_known;  /* offset 4: 1 = floor_height is the floor (only the height is estimated); 0 = estimate both */
    double floor_height;  /* offset 8: the floor's up-coordinate in the tracker's frame, when floor_known */
    double min_seconds;   /* offset 16: the samples must span at least this long (default 1) */
} sp_calibration_options;

/* 88 bytes. */
typedef struct sp_calibration_result {
    double floor_height;              /* offset 0: the floor's up-coordinate in the tracker's frame (m) */
    double user_height;               /* offset 8: m */
    double left_rotation_xyzw[4];     /* offset 16: the left controller's rotation offset (device -> wrist) */
    double right_rotation_xyzw[4];    /* offset 48: the right controller's */
    double position_spread_m;         /* offset 80: the largest device distance from its mean pose */
} sp_calibration_result;

SPARSEPOSE_C_API void SPARSEPOSE_C_CALL sp_calibration_options_default(sp_calibration_options* options);

/* Calibrates from `count` samples of the user standing still in the calibration pose (docs/tracker.md):
 * times[count] (s), heads / lefts / rights[count] (the tracker's frame). Estimates the floor height, the user
 * height and the controllers' rotation offsets, applies them and resets the tracker. options may be NULL
 * (defaults), result may be NULL. A moving user, a pose that is not the calibration pose, too short a span or
 * an untracked sample: SP_ERROR_INVALID_ARGUMENT, sp_last_error() says what was wrong, nothing is changed. */
SPARSEPOSE_C_API sp_status SPARSEPOSE_C_CALL sp_tracker_calibrate(sp_tracker* tracker, int32_t count, const double* times,
                                                                  const sp_device_pose* heads, const sp_device_pose* lefts,
                                                                  const sp_device_pose* rights,
                                                                  const sp_calibration_options* options,
                                                                  sp_calibration_result* result);

/* N trackers in one handle (runtime::TrackerBatch: one server tracking N users): every stream behaves as
 * its own sp_tracker fed the same pushes, and the model frames of all streams run in one step, which costs
 * less per stream than N separate trackers (bench/README.md). NULL on failure (see sp_last_error()). */
typedef struct sp_tracker_batch sp_tracker_batch;

SPARSEPOSE_C_API sp_tracker_batch* SPARSEPOSE_C_CALL sp_tracker_batch_create(const char* model_path, int32_t streams,
                                                                             const sp_tracker_options* options);
SPARSEPOSE_C_API void SPARSEPOSE_C_CALL sp_tracker_batch_destroy(sp_tracker_batch* batch); /* NULL is fine */
SPARSEPOSE_C_API int32_t SPARSEPOSE_C_CALL sp_tracker_batch_streams(const sp_tracker_batch* batch); /* 0 for NULL */

/* One push per stream: times[N], heads[N], lefts[N], rights[N] (N = the batch's streams). A stream with
 * nothing new is given its previous time (rejected: nothing runs for it). */
SPARSEPOSE_C_API sp_status SPARSEPOSE_C_CALL sp_tracker_batch_push(sp_tracker_batch* batch, const double* times,
                                                                   const sp_device_pose* heads, const sp_device_pose* lefts,
                                                                   const sp_device_pose* rights);

/* Stream `stream`'s newest pose, as sp_tracker_get_pose. */
SPARSEPOSE_C_API sp_status SPARSEPOSE_C_CALL sp_tracker_batch_get_pose(const sp_tracker_batch* batch, int32_t stream,
                                                                       double* local_xyzw, double* local_matrices,
                                                                       double* global_positions, double* global_xyzw,
                                                                       double* root_translation, sp_pose_info* info);

/* Resets one stream (as sp_tracker_reset), or every stream with stream = -1. */
SPARSEPOSE_C_API sp_status SPARSEPOSE_C_CALL sp_tracker_batch_reset(sp_tracker_batch* batch, int32_t stream);

#ifdef __cplusplus
}
#endif

#endif /* SPARSEPOSE_C_H */
