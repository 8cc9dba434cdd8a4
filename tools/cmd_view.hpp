#pragma once
// sparsepose view: writes one self-contained HTML page playing a prediction and the truth side by side.
#include <iostream>
#include <sparsepose/io/html_viewer.hpp>
#include <sparsepose/io/viewer_motion.hpp>
#include <sparsepose/runtime/viewer_inputs.hpp>

#include "body_option.hpp"
#include "cli.hpp"

namespace sparsepose::cli {

inline Command view_command() {
    Command c;
    c.name = "view";
    c.summary = "write an HTML page playing a predicted and a true motion side by side";
    c.help =
        "usage: sparsepose view --pred MOTION --truth MOTION --out VIEW.html [--bvh-scale S] [--fps F]\n"
        "                       [--body neutral|male|female] [--title TEXT]\n"
        "\n"
        "MOTION is one of\n"
        "  X.bvh          a BVH file (`track --out X.bvh` writes one);\n"
        "  X.jsonl        a pose stream of `track --out X.jsonl`, in any frame (mapped to Y up);\n"
        "  P.npz          a prediction file of `sparsepose eval --save-predictions`: --pred takes its\n"
        "                 pred_joints, --truth its true_joints (the same file may be given to both);\n"
        "  A.npz, PACK.npz:SEQUENCE  an AMASS file or MoSh pack sequence: its joints at 30 fps, as\n"
        "                 `track A.npz` sees them (the truth of a track of that file).\n"
        "A BVH that names all 22 SMPL joints (as `sparsepose track` writes them) is shown as the SMPL\n"
        "body; any other BVH with its own tree, which the other side must share. The page (no external\n"
        "files) shows the prediction in orange and the truth in blue, side by side or drawn over each\n"
        "other (Overlay), with a camera you orbit by dragging, play/pause, a frame slider and the\n"
        "per-frame error (mean joint distance, cm). Frame counts that differ: the shorter is shown,\n"
        "with a notice. See docs/viewer.md.\n"
        "\n"
        "  --bvh-scale S  BVH units -> meters (default 1; 0.01 for centimeter files)\n"
        "  --fps F        frame rate of .npz prediction files (default: the file's entry in the\n"
        "                 index.json beside it, else 30)\n"
        "  --body B       the body of AMASS inputs' joints (default neutral, the bundled models' body)\n"
        "  --title TEXT   page title (default 'sparsepose viewer')\n"
        "\n"
        "exit: 0 written, 2 bad usage or bad input (unreadable file, different skeletons)\n";
    c.run = [](const std::vector<std::string>& argv) -> int {
        Args args(argv, {"pred", "truth", "out", "bvh-scale", "fps", "body", "title"}, {});
        if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional()[0] + "'");
        const std::string pred = args.required("pred"), truth = args.required("truth"), out = args.required("out");
        io::ViewerLoadOptions opt;
        opt.bvh_scale = args.number("bvh-scale", 1.0);
        opt.npz_fps = args.number("fps", 0.0);
        if (!(opt.bvh_scale > 0)) throw UsageError("--bvh-scale must be positive");
        if (args.value("fps") && !(opt.npz_fps > 0)) throw UsageError("--fps must be positive");
        const body::BodyModel b = body_option(args);
        const body::Skeleton skeleton = body::Skeleton::make(b);
        io::ViewerPair pair =
            io::match_viewer_motions(runtime::load_viewer_input(pred, io::ViewerRole::pred, opt, skeleton),
                                     runtime::load_viewer_input(truth, io::ViewerRole::truth, opt, skeleton));
        if (!pair.notice.empty()) std::cerr << "sparsepose view: notice: " << pair.notice << "\n";
        io::write_viewer_html(out, pair, args.value_or("title", "sparsepose viewer"));
        std::cout << "wrote " << out << ": " << pair.frames << " frames, " << pair.pred.joints()
                  << " joints, mean error " << pair.mean_error_cm << " cm\n";
        return kExitOk;
    };
    return c;
}

}  // namespace sparsepose::cli
