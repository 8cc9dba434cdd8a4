#pragma once
// --body neutral|male|female (default neutral) of the commands that run FK on an AMASS input themselves
// (`sparsepose devices`, `sparsepose view`).
#include <sparsepose/body/skeleton.hpp>
#include <sparsepose/core/error.hpp>
#include <string>

#include "cli.hpp"

namespace sparsepose::cli {

inline body::BodyModel body_option(const Args& args) {
    try {
        return body::parse_body_model(args.value_or("body", "neutral"));
    } catch (const Error& e) {
        throw UsageError(std::string("--body: ") + e.what());
    }
}

}  // namespace sparsepose::cli
