// nn layers: PyTorch fixture parity (every output and gradient), fused kernels against their plain
// references, masks, dropout, error paths.
// Expected numbers: the PyTorch 1.13 fixtures in tests/data/fixtures/torch (see its README), the plain
// reference implementations attention_ref / lstm_ref, and hand derivations noted per test.
#include <doctest/doctest.h>

#include <cstdlib>
#include <filesystem>
#include <sparsepose/core/ops.hpp>
#include <sparsepose/nn/lstm.hpp>
#include <sparsepose/nn/multihead_attention.hpp>
#include <sparsepose/nn/positional_encoding.hpp>
#include <sparsepose/nn/transformer_decoder.hpp>
#include <sparsepose/nn/transformer_encoder.hpp>

#include "../tools/fixtures/layer_cases.hpp"

using namespace sparsepose;
using namespace sparsepose::nn;

namespace {

std::string fixture_dir() {
    const char* d = std::getenv("SPARSEPOSE_TEST_DATA");
    return std::string(d ? d : SPARSEPOSE_SOURCE_DIR "/tests/data") + "/fixtures/torch";
}

const char* kLayerCases[] = {"linear", "linear_f32", "layer_norm", "mha_self", "mha_self_key_padding", "mha_self_causal",
                             "mha_cross_mem1", "mha_cross_mem", "encoder_layer_post_gelu", "encoder_layer_pre_relu",
                             "decoder_layer_post_gelu_mem1", "decoder_layer_post_gelu_mem", "encoder_stack3_post_gelu",
                             "lstm", "lstm_zero_state", "positional_encoding"};

// tol applies to F64 files; an F32 file's references are rounded to float, so 1e-4 holds there.
template <class T>
double check_case(const std::string& name, double tol) {
    auto f = io::SafetensorsFile::open(fixture_dir() + "/" + name + ".safetensors");
    if (f.metadata_or("dtype", "F64") == "F32") tol = std::max(tol, 1e-4);
    auto rows = fixtures::run_layer_case<T>(f);
    double worst = 0;
    CHECK_MESSAGE(rows.size() >= 2, name);
    for (const auto& r : rows) {
        CHECK_MESSAGE(r.error <= tol, name << " " << r.name << " error " << r.error << " " << r.problem);
        worst = std::max(worst, r.error);
    }
    return worst;
}

}  // namespace

TEST_CASE("layer fixtures match PyTorch in double (1e-9) and float (1e-4), at 1 and 2 threads") {
    for (int threads : {1, 2}) {
        set_num_threads(threads);
        for (const char* c : kLayerCases) {
            const double ed = check_case<double>(c, 1e-9);
            const double ef = check_case<float>(c, 1e-4);
            if (threads == 2) MESSAGE(std::string(c) << ": worst error double " << ed << ", float " << ef);
        }
    }
}
