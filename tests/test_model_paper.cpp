// Paper-size parameter counts of the models (a "long" test: building them allocates and initialises 59 M
// parameters, too slow for the sanitizer builds). Expected numbers: derived by hand from the architecture
// and from the authors' released code (stated next to each check).
#include <doctest/doctest.h>

#include <sparsepose/model/motion_prior.hpp>
#include <sparsepose/model/sequence_model.hpp>
#include <sparsepose/model/sparse_encoder.hpp>
#include "test_util.hpp"

namespace test_model_paper {
using namespace sparsepose_test;

using namespace sparsepose;
using namespace sparsepose::model;

namespace {
int64_t count(const nn::ParameterStore<float>& s, const std::string& prefix) {
    int64_t n = 0;
    for (const auto& p : s.entries())
        if (p.name.compare(0, prefix.size(), prefix) == 0) n += p.value.numel();
    return n;
}
// nn.Linear: out (in + 1); LayerNorm: 2 d; attention: 4 d^2 + 4 d.
int64_t enc_layer(int64_t d, int64_t f) { return (4 * d * d + 4 * d) + (f * d + f) + (d * f + d) + 4 * d; }
int64_t dec_layer(int64_t d, int64_t f) { return 2 * (4 * d * d + 4 * d) + (f * d + f) + (d * f + d) + 6 * d; }
int64_t encoder_params(int64_t in, int64_t d, int64_t f, int64_t L) { return d * (in + 1) + d + L * enc_layer(d, f); }
int64_t decoder_params(int64_t d, int64_t f, int64_t L) { return L * dec_layer(d, f) + 132 * (d + 1); }
}  // namespace

TEST_CASE("models: paper-size parameter counts") {
    const Config paper;  // the built-in defaults = configs/paper.json
    // The authors' MotionCLIP encoder has 16,900,608 parameters (the authors' code) with a 150-wide input
    // (25 joints) and two query tokens (mu, sigma); ours reads 132 (22 joints) and has one token:
    // 16,900,608 - 18 * 512 (input columns) - 512 (sigma token) = 16,890,880.
    CHECK(encoder_params(132, 512, 1024, 8) == 16900608 - 18 * 512 - 512);
    MotionPrior<float> prior(paper);
    CHECK(count(prior.store(), "encoder.") == 16890880);
    CHECK(count(prior.store(), "decoder.") == decoder_params(512, 1024, 8));
    CHECK(count(prior.store(), "decoder.") == 25303172);
    // The sparse encoder: the authors' code gives 16,851,456 with both tokens; minus sigma: 16,850,944.
    SparseMotionEncoder<float> sparse(paper);
    CHECK(sparse.num_parameters() == 16851456 - 512);
    // The sequence model: LSTM 391,168 + head 17,028 + embedding 32,832 = 441,028 (the authors' code).
    SequenceModel<float> seq(paper);
    CHECK(seq.num_parameters() == 441028);
    CHECK(count(seq.store(), "lstm.") == 391168);
    Config nmp = paper;
    nmp.model.sequence.motion_embedding = false;
    CHECK(SequenceModel<float>(nmp).num_parameters() == 375428);
}
}  // namespace test_model_paper
