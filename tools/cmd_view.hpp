#pragma once
// sparsepose view: writes one self-contained HTML page playing a prediction and the truth side by side.
#include <iostream>
#include <sparsepose/io/html_viewer.hpp>
#include <sparsepose/io/viewer_motion.hpp>

#include "cli.hpp"

namespace sparsepose::cli {

inline Command view_command() {
    Command c;
    c.name = "view";
    c.summary = "write an HTML page playing a predicted and a true motion side by side";
    c.help =
        "usage: sparsepose view --pred MOTION --truth MOTION --out VIEW.html [--bvh-scale S] [--fps F]\n"
        "                       [--title TEXT]\n"
        "\n"
        "MOTION is a BVH file or a prediction file (.npz) of `sparsepose eval --save-predictions`:\n"
        "--pred takes its pred_joints, --truth its true_joints (the same file may be given to both).\n"
        "A BVH that names all 22 SMPL joints (as `sparsepose track` writes them) is shown as the SMPL\n"
        "body; any other BVH with its own tree, which the other side must share. The page (no external\n"
        "files) shows the prediction in orange (left) and the truth in blue (right), with play/pause, a\n"
        "frame slider and the per-frame error (mean joint distance, cm). Frame counts that differ: the\n"
        "shorter is shown, with a notice. See docs/viewer.md.\n"
        "\n"
        "  --bvh-scale S  BVH units -> meters (default 1; 0.01 for centimeter files)\n"
        "  --fps F        frame rate of .npz prediction files (default: the file's entry in the\n"
        "                 index.json beside it, else 30)\n"
        "  --title TEXT   page title (default 'sparsepose viewer')\n"
        "\n"
        "exit: 0 written, 2 bad usage or bad input (unreadable file, different skeletons)\n";
    c.run = [](const std::vector<std::string>& argv) -> int {
        Args args(argv, {"pred", "truth", "out", "bvh-scale", "fps", "title"}, {});
        if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional()[0] + "'");
        const std::string pred = args.required("pred"), truth = args.required("truth"), out = args.required("out");
        io::ViewerLoadOptions opt;
        opt.bvh_scale = args.number("bvh-scale", 1.0);
        opt.npz_fps = args.number("fps", 0.0);
        if (!(opt.bvh_scale > 0)) throw UsageError("--bvh-scale must be positive");
        if (args.value("fps") && !(opt.npz_fps > 0)) throw UsageError("--fps must be positive");
        io::ViewerPair pair = io::match_viewer_motions(io::load_viewer_motion(pred, io::ViewerRole::pred, opt),
                                                       io::load_viewer_motion(truth, io::ViewerRole::truth, opt));
        if (!pair.notice.empty()) std::cerr << "sparsepose view: notice: " << pair.notice << "\n";
        io::write_viewer_html(out, pair, args.value_or("title", "sparsepose viewer"));
        std::cout << "wrote " << out << ": " << pair.frames << " frames, " << pair.pred.joints()
                  << " joints, mean error " << pair.mean_error_cm << " cm\n";
        return kExitOk;
    };
    return c;
}

}  // namespace sparsepose::cli
