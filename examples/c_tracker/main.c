/* The sparsepose C API from plain C99: a tracker in the OpenXR frame (Y up, -Z forward) over a synthetic
 * headset + controller stream at 72 Hz, with the controllers' tracking lost for a second in the middle.
 *
 *   c_tracker MODEL.safetensors [SECONDS]
 *
 * Prints the head, wrist and pelvis positions every half second and the input statuses; exits 0 when every
 * pose was valid and finite. MODEL: a `sparsepose export` file, e.g. data/models/tiny_tracker.safetensors
 * (a random-init model: the motion is meaningless, the API is not). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include <sparsepose/runtime/sparsepose_c.h>

static void set_pose(sp_device_pose* d, double x, double y, double z, double yaw, int tracked) {
    d->position[0] = x;
    d->position[1] = y;
    d->position[2] = z;
    /* a rotation by yaw about +Y: [x, y, z, w] = [0, sin(yaw/2), 0, cos(yaw/2)] */
    d->rotation_xyzw[0] = 0.0;
    d->rotation_xyzw[1] = sin(0.5 * yaw);
    d->rotation_xyzw[2] = 0.0;
    d->rotation_xyzw[3] = cos(0.5 * yaw);
    d->tracked = tracked;
    d->reserved = 0;
}

int main(int argc, char** argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s MODEL.safetensors [SECONDS]\n", argv[0]);
        return 2;
    }
    const double seconds = argc > 2 ? atof(argv[2]) : 4.0;
    printf("sparsepose %s\n", sp_version());

    sp_tracker_options options;
    sp_tracker_options_default(&options);
    options.frame = SP_FRAME_OPENXR;
    options.offsets = SP_OFFSETS_VR_ESTIMATES;
    options.floor_height = 0.0; /* STAGE space: the floor is y = 0 */
    options.user_height = 1.75;
    sp_tracker* tracker = sp_tracker_create(argv[1], &options);
    if (!tracker) {
        fprintf(stderr, "c_tracker: %s\n", sp_last_error());
        return 1;
    }

    double positions[SP_NUM_JOINTS * 3], local_xyzw[SP_NUM_JOINTS * 4], root[3];
    sp_pose_info info;
    int bad = 0, frames = 0;
    const double rate = 72.0; /* a headset's display rate: the tracker resamples to the model's 30 fps */
    for (int i = 0; i < (int)(seconds * rate); ++i) {
        const double t = i / rate;
        const double sway = 0.05 * sin(2.0 * t), yaw = 0.3 * sin(0.7 * t);
        const int hands = !(t > 1.5 && t < 2.5); /* controllers lost for a second */
        sp_device_pose head, left, right;
        set_pose(&head, sway, 1.62, 0.0, yaw, 1);
        set_pose(&left, sway - 0.2, 1.05, -0.3 + 0.1 * sin(3.0 * t), yaw, hands);
        set_pose(&right, sway + 0.2, 1.05, -0.3 - 0.1 * sin(3.0 * t), yaw, hands);
        if (sp_tracker_push(tracker, t, &head, &left, &right) != SP_OK) {
            fprintf(stderr, "c_tracker: push: %s\n", sp_last_error());
            bad = 1;
            break;
        }
        const sp_status s = sp_tracker_get_pose(tracker, local_xyzw, NULL, positions, NULL, root, &info);
        if (s != SP_OK) {
            fprintf(stderr, "c_tracker: get_pose: %s\n", sp_last_error());
            bad = 1;
            break;
        }
        for (int k = 0; k < SP_NUM_JOINTS * 3; ++k)
            if (!isfinite(positions[k])) bad = 1;
        frames += info.model_frames_run;
        if (i % 36 == 0)
            printf("t=%5.2f tick=%5.2f head=(%6.3f %6.3f %6.3f) lwrist=(%6.3f %6.3f %6.3f) rwrist=(%6.3f %6.3f %6.3f) "
                   "pelvis=(%6.3f %6.3f %6.3f) inputs=%d,%d,%d%s\n",
                   t, info.time, positions[15 * 3], positions[15 * 3 + 1], positions[15 * 3 + 2], positions[20 * 3],
                   positions[20 * 3 + 1], positions[20 * 3 + 2], positions[21 * 3], positions[21 * 3 + 1],
                   positions[21 * 3 + 2], root[0], root[1], root[2], info.input_status[0], info.input_status[1],
                   info.input_status[2], info.cold_start ? " (cold start)" : "");
    }
    printf("%d model frames at 30 fps from %d pushes at %.0f Hz: %s\n", frames, (int)(seconds * rate), rate,
           bad ? "FAILED" : "ok");
    sp_tracker_destroy(tracker);
    return bad ? 1 : 0;
}
