/* A recorded device stream through the sparsepose C API, from plain C99: the reference output that the C#
 * program of examples/csharp (the same calls through P/Invoke) is checked against.
 *
 *   c_track_csv MODEL.safetensors DEVICES.csv [openxr|unity|amass|internal] [none|vr]
 *
 * DEVICES.csv: the device CSV of docs/track_input.md with its 25 columns in the order `sparsepose devices`
 * writes them (t, head_px .. head_tracked, left_..., right_...); `#` lines are skipped. Frame default
 * openxr, offsets default none (the bundled tests/data/track/cmu_01_01_openxr.csv holds the SMPL joints
 * themselves). Prints one line per push on stdout:
 *
 *   PUSH TICK VALID MODEL_FRAMES ROOT_X ROOT_Y ROOT_Z  J0_X J0_Y J0_Z ... J21_X J21_Y J21_Z
 *
 * (the push index, the pose's 30 fps tick time, whether the pose is valid, the model frames this push ran,
 * the root translation and the 22 global joint positions in the input's frame, every number with 17
 * significant digits so that another program can compare exactly), and a summary on stderr. Exit 0 when
 * every push was accepted and every number is finite, 1 on an API error, 2 on bad usage or input. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <sparsepose/runtime/sparsepose_c.h>

#define COLUMNS 25

static const char* const kHeader =
    "t,head_px,head_py,head_pz,head_qx,head_qy,head_qz,head_qw,head_tracked,"
    "left_px,left_py,left_pz,left_qx,left_qy,left_qz,left_qw,left_tracked,"
    "right_px,right_py,right_pz,right_qx,right_qy,right_qz,right_qw,right_tracked";

/* Removes a trailing "\n" / "\r\n"; returns the length left. */
static size_t chomp(char* line) {
    size_t n = strlen(line);
    while (n > 0 && (line[n - 1] == '\n' || line[n - 1] == '\r')) line[--n] = '\0';
    return n;
}

/* Parses the 25 comma-separated numbers of one sample line; 0 on success. */
static int parse_sample(char* line, double values[COLUMNS]) {
    char* p = line;
    for (int c = 0; c < COLUMNS; ++c) {
        char* end = NULL;
        values[c] = strtod(p, &end);
        if (end == p) return 1;
        p = end;
        if (c + 1 < COLUMNS) {
            if (*p != ',') return 1;
            ++p;
        }
    }
    return *p == '\0' ? 0 : 1;
}

/* The device columns starting at column `first`: px py pz qx qy qz qw tracked. */
static sp_device_pose device_at(const double values[COLUMNS], int first) {
    sp_device_pose d;
    for (int k = 0; k < 3; ++k) d.position[k] = values[first + k];
    for (int k = 0; k < 4; ++k) d.rotation_xyzw[k] = values[first + 3 + k];
    d.tracked = values[first + 7] != 0.0;
    d.reserved = 0;
    return d;
}

static int parse_frame(const char* s, sp_frame* frame) {
    if (strcmp(s, "openxr") == 0) *frame = SP_FRAME_OPENXR;
    else if (strcmp(s, "unity") == 0) *frame = SP_FRAME_UNITY;
    else if (strcmp(s, "amass") == 0) *frame = SP_FRAME_AMASS;
    else if (strcmp(s, "internal") == 0) *frame = SP_FRAME_INTERNAL;
    else return 1;
    return 0;
}

int main(int argc, char** argv) {
    if (argc < 3 || argc > 5) {
        fprintf(stderr, "usage: %s MODEL.safetensors DEVICES.csv [openxr|unity|amass|internal] [none|vr]\n", argv[0]);
        return 2;
    }
    sp_tracker_options options;
    sp_tracker_options_default(&options);
    options.offsets = SP_OFFSETS_NONE;
    sp_frame frame = SP_FRAME_OPENXR;
    if (argc > 3 && parse_frame(argv[3], &frame) != 0) {
        fprintf(stderr, "c_track_csv: unknown frame '%s' (openxr, unity, amass or internal)\n", argv[3]);
        return 2;
    }
    options.frame = frame;
    if (argc > 4) {
        if (strcmp(argv[4], "none") == 0) options.offsets = SP_OFFSETS_NONE;
        else if (strcmp(argv[4], "vr") == 0) options.offsets = SP_OFFSETS_VR_ESTIMATES;
        else {
            fprintf(stderr, "c_track_csv: unknown offsets '%s' (none or vr)\n", argv[4]);
            return 2;
        }
    }
    FILE* csv = fopen(argv[2], "r");
    if (!csv) {
        fprintf(stderr, "c_track_csv: cannot open %s\n", argv[2]);
        return 2;
    }
    sp_tracker* tracker = sp_tracker_create(argv[1], &options);
    if (!tracker) {
        fprintf(stderr, "c_track_csv: %s\n", sp_last_error());
        fclose(csv);
        return 1;
    }

    static char line[65536];
    double values[COLUMNS], positions[SP_NUM_JOINTS * 3], root[3];
    sp_pose_info info;
    int status = 0, header_seen = 0, pushes = 0, valid = 0, frames = 0;
    for (int line_no = 1; fgets(line, sizeof line, csv); ++line_no) {
        if (chomp(line) == 0 || line[0] == '#') continue;
        if (!header_seen) {
            if (strcmp(line, kHeader) != 0) {
                fprintf(stderr, "c_track_csv: %s:%d: expected the header\n  %s\n", argv[2], line_no, kHeader);
                status = 2;
                break;
            }
            header_seen = 1;
            continue;
        }
        if (parse_sample(line, values) != 0) {
            fprintf(stderr, "c_track_csv: %s:%d: not %d comma-separated numbers\n", argv[2], line_no, COLUMNS);
            status = 2;
            break;
        }
        const sp_device_pose head = device_at(values, 1), left = device_at(values, 9), right = device_at(values, 17);
        if (sp_tracker_push(tracker, values[0], &head, &left, &right) != SP_OK ||
            sp_tracker_get_pose(tracker, NULL, NULL, positions, NULL, root, &info) != SP_OK) {
            fprintf(stderr, "c_track_csv: %s:%d: %s\n", argv[2], line_no, sp_last_error());
            status = 1;
            break;
        }
        printf("%d %.17g %d %d", pushes, info.time, info.valid, info.model_frames_run);
        for (int k = 0; k < 3; ++k) printf(" %.17g", root[k]);
        for (int k = 0; k < SP_NUM_JOINTS * 3; ++k) {
            printf(" %.17g", positions[k]);
            if (!isfinite(positions[k])) status = 1;
        }
        printf("\n");
        ++pushes;
        valid += info.valid;
        frames += info.model_frames_run;
    }
    if (status == 0 && !header_seen) {
        fprintf(stderr, "c_track_csv: %s: no header line\n", argv[2]);
        status = 2;
    }
    fprintf(stderr, "c_track_csv: %d pushes, %d valid poses, %d model frames at 30 fps%s\n", pushes, valid, frames,
            status == 0 ? "" : " (FAILED)");
    sp_tracker_destroy(tracker);
    fclose(csv);
    return status;
}
