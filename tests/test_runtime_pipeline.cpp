// runtime/model_bundle.hpp (the tracker model file) and runtime/pipeline.hpp (the streaming pipeline).
// Where expected numbers come from:
//  - the streaming prediction is compared, frame by frame, with the offline causal predictor
//    eval::SequenceModelPredictor::predict_6d (what `sparsepose eval` runs) and with ReferencePipeline
//    (the models' own infer() on each padded window), within 1e-5, on a real motion (the 16 frames of AMASS
//    CMU 01_01 in tests/data/fk_truth, sparse signals from its FK truth) and a longer synthetic one;
//  - determinism: bit-identical outputs across two pipelines, after reset(), at 1 and 2 threads (up to
//    float rounding between thread counts, compared at 1e-5);
//  - the bundle file: a written and re-loaded bundle predicts bit-identically; every validation error is
//    provoked with a handcrafted file (one defect each) and its message checked for the field named;
//  - export: handmade run directories (the CRC check of the sparse run, as eval; the ablation).
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <sparsepose/core/parallel.hpp>
#include <sparsepose/io/safetensors_writer.hpp>
#include <sparsepose/eval/evaluate.hpp>
#include <sparsepose/eval/pipeline_predictor.hpp>
#include <sparsepose/io/npy.hpp>
#include <sparsepose/runtime/model_bundle.hpp>
#include <sparsepose/runtime/pipeline.hpp>
#include <sparsepose/runtime/reference_pipeline.hpp>
#include <unistd.h>

#include <fstream>
#include <sstream>

#include <sparsepose/runtime/model_export.hpp>
#include "test_util.hpp"

namespace test_runtime_pipeline {
using namespace sparsepose_test;

using namespace sparsepose;
namespace fs = std::filesystem;

namespace {

model::Config make_config(int64_t window, bool embedding, int64_t d = 16, int64_t layers = 2, uint64_t seed = 3) {
    nlohmann::json j = nlohmann::json::parse(R"({
      "format": "sparsepose-config", "version": 1, "name": "rt", "seed": 3,
      "model": {"prior": {"d_model": 16, "layers": 2, "heads": 2, "feedforward": 24},
                "sparse": {"d_model": 16, "layers": 2, "heads": 2, "feedforward": 24},
                "embedding_dim": 8, "sequence": {"hidden": 12, "layers": 2}},
      "loss": {"warmup": 1}})");
    j["window"] = window;
    j["seed"] = seed;
    for (const char* k : {"prior", "sparse"}) {
        j["model"][k]["d_model"] = d;
        j["model"][k]["layers"] = layers;
    }
    j["model"]["sequence"]["motion_embedding"] = embedding;
    return model::parse_config(j, "runtime-test");
}

std::vector<double> npy_doubles(const fs::path& p) {
    const io::NpyArray a = io::read_npy(p.string());
    REQUIRE(a.dtype == "<f8");
    std::vector<double> v(static_cast<size_t>(a.numel()));
    std::memcpy(v.data(), a.bytes.data(), a.bytes.size());
    return v;
}

// Raw sparse signals [N, 54] of a real motion: AMASS CMU 01_01 (tests/data/fk_truth, 16 frames).
Tensor<float> real_sparse() {
    const fs::path dir = test_data_dir() / "fk_truth" / "CMU_01_01" / "neutral_beta0";
    const std::vector<double> R = npy_doubles(dir / "global_rotmats_22.npy"), P = npy_doubles(dir / "joints_22.npy");
    const int64_t n = static_cast<int64_t>(P.size() / 66);
    REQUIRE(n >= 10);
    const Tensor<double> X = data::sparse_signals<double>(R.data(), P.data(), n, data::SignalLayout::paper);
    Tensor<float> out(Shape{n, 54});
    for (int64_t i = 0; i < n * 54; ++i) out[i] = static_cast<float>(X[i]);
    return out;
}

// A longer synthetic signal stream [n, 54] (smooth, roughly the scale of real signals).
Tensor<float> synthetic_sparse(int64_t n, uint64_t seed) {
    Rng rng(seed);
    Tensor<float> x(Shape{n, 54});
    std::vector<double> base(54), rate(54);
    for (auto& b : base) b = rng.normal();
    for (auto& r : rate) r = 0.05 * rng.normal();
    for (int64_t t = 0; t < n; ++t)
        for (int k = 0; k < 54; ++k)
            x[t * 54 + k] = static_cast<float>(base[static_cast<size_t>(k)] + std::sin(rate[static_cast<size_t>(k)] * double(t) * 7.0));
    return x;
}

struct Models {
    model::Config seq_cfg, sparse_cfg;
    std::unique_ptr<model::SequenceModel<float>> seq;
    std::unique_ptr<model::SparseMotionEncoder<float>> sparse;
    runtime::ModelBundle bundle() const {
        return runtime::borrow_model_bundle(*seq, seq_cfg, sparse.get(), sparse ? &sparse_cfg : nullptr);
    }
};

Models make_models(int64_t seq_window, int64_t enc_window, bool embedding, int64_t d = 16, int64_t layers = 2) {
    Models m;
    m.seq_cfg = make_config(seq_window, embedding, d, layers, 3);
    m.sparse_cfg = make_config(enc_window, embedding, d, layers, 4);
    m.seq = std::make_unique<model::SequenceModel<float>>(m.seq_cfg);
    if (embedding) m.sparse = std::make_unique<model::SparseMotionEncoder<float>>(m.sparse_cfg);
    return m;
}

Tensor<float> offline(const Models& m, const Tensor<float>& x) {
    eval::SequenceModelPredictor<float> p(*m.seq, m.sparse.get(), m.seq_cfg.window, 32);
    return p.predict_6d(x);
}

template <class P>
Tensor<float> stream(P& p, const Tensor<float>& x) {
    const int64_t n = x.dim(0);
    Tensor<float> out(Shape{n, 132});
    for (int64_t t = 0; t < n; ++t) {
        const float* y = p.step(x.data() + t * 54);
        std::copy(y, y + 132, out.data() + t * 132);
    }
    return out;
}

double max_abs_diff(const Tensor<float>& a, const Tensor<float>& b) {
    REQUIRE(a.shape() == b.shape());
    double w = 0;
    for (int64_t i = 0; i < a.numel(); ++i) w = std::max(w, std::fabs(double(a[i]) - double(b[i])));
    return w;
}

bool bit_identical(const Tensor<float>& a, const Tensor<float>& b) {
    return a.shape() == b.shape() && std::memcmp(a.data(), b.data(), static_cast<size_t>(a.numel()) * 4) == 0;
}

fs::path temp_dir() {
    const fs::path d = fs::temp_directory_path() / ("sparsepose_rt_" + std::to_string(::getpid()));
    fs::create_directories(d);
    return d;
}

std::string error_of(const std::function<void()>& f) {
    try {
        f();
    } catch (const Error& e) {
        return e.what();
    }
    return "(no error)";
}

}  // namespace

TEST_CASE("pipeline: streaming equals the offline causal predictor on a real motion, cold start included") {
    const Tensor<float> x = real_sparse();  // 16 frames
    for (bool emb : {true, false}) {
        CAPTURE(emb);
        // S = 6, W = 9: both windows fill during the sequence; cold start padding on the first frames.
        const Models m = make_models(6, 9, emb);
        const Tensor<float> want = offline(m, x);
        runtime::StreamingPipeline p(m.bundle());
        CHECK(p.sequence_window() == 6);
        CHECK(p.encoder_window() == (emb ? 9 : 0));
        CHECK(p.frames_seen() == 0);
        const Tensor<float> got = stream(p, x);
        CHECK(p.frames_seen() == x.dim(0));
        const double d = max_abs_diff(got, want);
        MESSAGE("streaming vs predict_6d, real motion, embedding ", emb, ": max |diff| ", d);
        CHECK(d < 1e-5);
        // The first frame alone (cold start) is exactly a predict_6d of one frame.
        p.reset();
        CHECK(p.frames_seen() == 0);
        const Tensor<float> again = stream(p, x);
        CHECK(bit_identical(got, again));  // reset() forgets everything
        runtime::ReferencePipeline ref(m.bundle());
        CHECK(max_abs_diff(stream(ref, x), want) < 1e-5);
    }
}

TEST_CASE("eval's pipeline predictor (eval --precision) equals SequenceModelPredictor at fp32; bf16 stays close") {
    const Tensor<float> x = real_sparse();  // 16 frames
    const Models m = make_models(6, 9, true);
    eval::EvalSequence s;
    s.name = "real";
    s.sparse = x;
    const eval::SequenceModelPredictor<float> offline_p(*m.seq, m.sparse.get(), m.seq_cfg.window, 32);
    const Tensor<double> want = offline_p(s);  // [16, 22, 3, 3]
    runtime::StreamingPipeline fp32(m.bundle());
    const eval::Predictor p = eval::pipeline_predictor(fp32);
    for (int pass = 0; pass < 2; ++pass) {  // the pipeline is reset before every sequence
        const Tensor<double> got = p(s);
        REQUIRE(got.shape() == want.shape());
        double d = 0;
        for (int64_t i = 0; i < got.numel(); ++i) d = std::max(d, std::fabs(got[i] - want[i]));
        CHECK(d < 1e-5);
    }
    if (kernels::cpu_supports_bf16() && kernels::kernel_path() == kernels::KernelPath::avx512) {
        runtime::StreamingPipeline bf16(m.bundle(), 1, kernels::Precision::bf16);
        const Tensor<double> got = eval::pipeline_predictor(bf16)(s);
        double d = 0;
        for (int64_t i = 0; i < got.numel(); ++i) d = std::max(d, std::fabs(got[i] - want[i]));
        CHECK(d > 0.0);
        CHECK(d < 0.05);  // rotation-matrix entries of a small random model: a sanity bound
    }
    runtime::StreamingPipeline two(m.bundle(), 2);
    CHECK_THROWS_WITH_AS(eval::pipeline_predictor(two), doctest::Contains("single-stream"), Error);
}

TEST_CASE("pipeline: long synthetic stream, windows wrap many times, 1 and 2 threads, two pipelines") {
    const Tensor<float> x = synthetic_sparse(70, 11);
    const Models m = make_models(12, 10, true, 32, 3);
    const Tensor<float> want = offline(m, x);
    const int saved = num_threads();
    set_num_threads(1);
    runtime::StreamingPipeline a(m.bundle());
    const Tensor<float> one = stream(a, x);
    set_num_threads(2);
    runtime::StreamingPipeline b(m.bundle());
    const Tensor<float> two = stream(b, x);
    runtime::StreamingPipeline c(m.bundle());
    const Tensor<float> two_again = stream(c, x);
    set_num_threads(saved);
    MESSAGE("streaming vs predict_6d, 70 synthetic frames: max |diff| ", max_abs_diff(one, want), " (1 thread), ",
            max_abs_diff(two, want), " (2 threads)");
    CHECK(max_abs_diff(one, want) < 1e-5);
    CHECK(max_abs_diff(two, want) < 1e-5);
    CHECK(max_abs_diff(one, two) < 1e-5);
    CHECK(bit_identical(two, two_again));
    // Changing a future frame never changes an earlier output (causality).
    Tensor<float> y = x.clone();
    for (int k = 0; k < 54; ++k) y[50 * 54 + k] += 1.0f;
    runtime::StreamingPipeline d(m.bundle());
    const Tensor<float> changed = stream(d, y);
    for (int64_t t = 0; t < 70; ++t) {
        const bool same = std::memcmp(changed.data() + t * 132, two_again.data() + t * 132, 132 * 4) == 0;
        if (t < 50) CHECK(same);
        if (t == 50) CHECK(!same);
    }
}

TEST_CASE("pipeline: bad input") {
    const Models m = make_models(4, 4, true);
    runtime::StreamingPipeline p(m.bundle());
    CHECK(error_of([&] { p.step(nullptr); }).find("null") != std::string::npos);
    CHECK(error_of([&] { runtime::borrow_model_bundle(*m.seq, m.seq_cfg, nullptr, nullptr); }).find("no sparse encoder") !=
          std::string::npos);
}

TEST_CASE("model bundle: written, loaded back, predicts bit-identically") {
    const fs::path dir = temp_dir();
    const Tensor<float> x = real_sparse();
    for (bool emb : {true, false}) {
        CAPTURE(emb);
        const Models m = make_models(6, 8, emb);
        const std::string path = (dir / (emb ? "full.safetensors" : "nmp.safetensors")).string();
        runtime::write_model_bundle(path, *m.seq, m.seq_cfg, m.sparse.get(), emb ? &m.sparse_cfg : nullptr,
                                    {{"prior_run", "p"}});
        const runtime::ModelBundle b = runtime::load_model_bundle(path);
        CHECK(b.metadata.at("tracker_format") == "sparsepose-tracker-model");
        CHECK(b.metadata.at("prior_run") == "p");
        CHECK(b.sequence_window() == 6);
        CHECK(b.encoder_window() == (emb ? 8 : 0));
        CHECK((b.sparse != nullptr) == emb);
        runtime::StreamingPipeline p1(m.bundle()), p2(b);
        CHECK(bit_identical(stream(p1, x), stream(p2, x)));
        CHECK(p2.skeleton().body() == body::BodyModel::neutral);
        // A single-stage loader refuses the bundle (it is no sequence_model file).
        model::SequenceModel<float> s(m.seq_cfg);
        CHECK(error_of([&] { model::load_model(path, s); }).find("tracker_model") != std::string::npos);
    }
    fs::remove_all(dir);
}

namespace {

// Writes a bundle of `m` with the metadata `edit`ed and tensors renamed / dropped / reshaped, for the
// error-path tests (one defect per file).
std::string handcrafted(const fs::path& dir, const std::string& name, const Models& m,
                        const std::function<void(std::map<std::string, std::string>&)>& edit,
                        const std::function<bool(std::string&, Tensor<float>&)>& tensor_edit = nullptr) {
    const std::string good = (dir / "good.safetensors").string();
    runtime::write_model_bundle(good, *m.seq, m.seq_cfg, m.sparse.get(), m.sparse ? &m.sparse_cfg : nullptr);
    const io::SafetensorsFile f = io::SafetensorsFile::open(good);
    std::map<std::string, std::string> meta = f.metadata();
    edit(meta);
    io::SafetensorsWriter w;
    for (const auto& [k, v] : meta) w.set_metadata(k, v);
    for (const auto& e : f.entries()) {
        std::string n = e.name;
        Tensor<float> t = f.tensor<float>(e.name);
        if (tensor_edit && !tensor_edit(n, t)) continue;
        w.add(n, t);
    }
    const std::string path = (dir / (name + ".safetensors")).string();
    w.write(path);
    return path;
}

}  // namespace

TEST_CASE("model bundle: every validation error names the file, the field and the problem") {
    const fs::path dir = temp_dir();
    const Models m = make_models(6, 8, true);
    auto err = [&](const std::string& name, const std::function<void(std::map<std::string, std::string>&)>& edit,
                   const std::function<bool(std::string&, Tensor<float>&)>& tedit = nullptr) {
        const std::string path = handcrafted(dir, name, m, edit, tedit);
        const std::string e = error_of([&] { runtime::load_model_bundle(path); });
        if (name != "ok") CHECK(e.find(name + ".safetensors") != std::string::npos);
        return e;
    };
    auto none = [](std::map<std::string, std::string>&) {};
    CHECK(err("ok", none) == "(no error)");
    CHECK(err("no_format", [](auto& md) { md.erase("tracker_format"); }).find("not a tracker model file") != std::string::npos);
    CHECK(err("wrong_format", [](auto& md) { md["tracker_format"] = "other"; }).find("\"other\"") != std::string::npos);
    CHECK(err("future_version", [](auto& md) { md["tracker_format_version"] = "2"; }).find("tracker_format_version': 2 is not supported") !=
          std::string::npos);
    CHECK(err("bad_version", [](auto& md) { md["tracker_format_version"] = "one"; }).find("must be an integer") != std::string::npos);
    CHECK(err("wrong_kind", [](auto& md) { md["model"] = "sequence_model"; }).find("'model'") != std::string::npos);
    CHECK(err("no_config", [](auto& md) { md.erase("config"); }).find("'config'") != std::string::npos);
    CHECK(err("bad_body", [](auto& md) { md["body"] = "robot"; }).find("robot") != std::string::npos);
    CHECK(err("body_mismatch", [](auto& md) { md["body"] = "male"; }).find("differs from the config") != std::string::npos);
    CHECK(err("bad_layout", [](auto& md) { md["feature_layout"] = "avatarposer"; }).find("feature_layout") != std::string::npos);
    CHECK(err("bad_fps", [](auto& md) { md["fps"] = "60"; }).find("'fps'") != std::string::npos);
    CHECK(err("bad_window", [](auto& md) { md["sequence_window"] = "7"; }).find("sequence_window") != std::string::npos);
    CHECK(err("bad_enc_window", [](auto& md) { md["encoder_window"] = "9"; }).find("encoder_window") != std::string::npos);
    CHECK(err("no_sparse_config", [](auto& md) { md.erase("sparse_config"); }).find("sparse_config") != std::string::npos);
    CHECK(err("bad_sparse_config", [](auto& md) { md["sparse_config"] = "{"; }).find("not valid JSON") != std::string::npos);
    CHECK(err("emb_mismatch", [](auto& md) { md["motion_embedding"] = "false"; }).find("motion_embedding") != std::string::npos);
    const std::string missing = err("missing_tensor", none, [](std::string& n, Tensor<float>&) { return n != "sequence_model.head.bias"; });
    CHECK(missing.find("missing 1 tensor(s): 'sequence_model.head.bias'") != std::string::npos);
    const std::string missing_sp =
        err("missing_sparse", none, [](std::string& n, Tensor<float>&) { return n != "sparse_encoder.latent_token"; });
    CHECK(missing_sp.find("sparse encoder") != std::string::npos);
    CHECK(missing_sp.find("'sparse_encoder.latent_token'") != std::string::npos);
    const std::string shaped = err("misshaped", none, [](std::string& n, Tensor<float>& t) {
        if (n == "sequence_model.head.bias") t = Tensor<float>(Shape{131});
        return true;
    });
    CHECK(shaped.find("mis-shaped 1 tensor(s): 'sequence_model.head.bias' (file [131], model [132])") != std::string::npos);
    const std::string stray = err("stray", none, [](std::string& n, Tensor<float>&) {
        if (n == "sequence_model.head.bias") n = "head.bias";
        return true;
    });
    CHECK(stray.find("tensor 'head.bias'") != std::string::npos);
    const std::string nan = err("nan_value", none, [](std::string& n, Tensor<float>& t) {
        if (n == "sequence_model.head.bias") t[3] = std::nanf("");
        return true;
    });
    CHECK(nan.find("not finite") != std::string::npos);
    // A small file whose stored config describes a large model is refused before the model is allocated
    // (8 h^2 per LSTM layer: 8 * 2048^2 * layers values, against the tiny model's tensors).
    const std::string big_seq = err("big_config", [](auto& md) {
        nlohmann::json j = nlohmann::json::parse(md["config"]);
        j["model"]["sequence"]["hidden"] = 2048;
        md["config"] = j.dump();
    });
    CHECK(big_seq.find("sequence model: the stored config describes about") != std::string::npos);
    CHECK(big_seq.find("values under 'sequence_model.'") != std::string::npos);
    const std::string big_sparse = err("big_sparse_config", [](auto& md) {
        nlohmann::json j = nlohmann::json::parse(md["sparse_config"]);
        j["model"]["sparse"]["layers"] = 48;
        j["model"]["sparse"]["feedforward"] = 16384;
        md["sparse_config"] = j.dump();
    });
    CHECK(big_sparse.find("sparse encoder: the stored config describes about") != std::string::npos);
    // A No Motion Prior bundle must not carry sparse encoder tensors.
    const Models nmp = make_models(6, 8, false);
    const std::string path = handcrafted(dir, "nmp_plus_sparse", nmp, none, [](std::string& n, Tensor<float>& t) {
        if (n == "sequence_model.head.bias") {
            n = "sparse_encoder.latent_token";
            t = Tensor<float>(Shape{16});
        }
        return true;
    });
    CHECK(error_of([&] { runtime::load_model_bundle(path); }).find("has no sparse encoder") != std::string::npos);
    // A single-stage model file is not a bundle.
    const std::string single = (dir / "single.safetensors").string();
    model::save_model(single, *m.seq, m.seq_cfg);
    CHECK(error_of([&] { runtime::load_model_bundle(single); }).find("holds a sequence_model") != std::string::npos);
    fs::remove_all(dir);
}

// ---- runtime::export_model (sparsepose export) over handmade run directories ------------------------------

namespace {

// A finished run directory of `stage` holding `model` (model.safetensors + run.json).
template <class M>
void make_run(const fs::path& dir, const M& model, const model::Config& cfg, const std::string& stage,
              const std::map<std::string, std::string>& extra, const nlohmann::json& inputs) {
    fs::create_directories(dir);
    std::map<std::string, std::string> meta = extra;
    meta["stage"] = stage;
    model::save_model((dir / "model.safetensors").string(), model, cfg, meta);
    std::ofstream((dir / "run.json").string()) << nlohmann::json({{"stage", stage}, {"inputs", inputs}}).dump(2);
}

}  // namespace

TEST_CASE("export: a sequence run + its sparse run -> one tracker model, CRC and ablation checks") {
    const fs::path dir = temp_dir() / "export";
    const Models m = make_models(6, 8, true);
    const fs::path sdir = dir / "sparse", qdir = dir / "seq", pdir = dir / "prior", odir = dir / "other_sparse";
    make_run(sdir, *m.sparse, m.sparse_cfg, "sparse", {}, nlohmann::json::object());
    const uint32_t crc = train::file_crc32((sdir / "model.safetensors").string());
    make_run(qdir, *m.seq, m.seq_cfg, "seq", {{"sparse_model_crc32", std::to_string(crc)}}, {{"sparse", sdir.string()}});
    model::MotionPrior<float> prior(m.seq_cfg);
    make_run(pdir, prior, m.seq_cfg, "prior", {}, nlohmann::json::object());
    std::ostringstream log;
    runtime::ExportRequest q;
    q.seq_dir = qdir.string();
    q.prior_dir = pdir.string();
    q.out = (dir / "out" / "model.safetensors").string();
    q.log = &log;
    q.metadata["source_commit"] = "0123abc";  // --meta: provenance entries are stored as given
    const runtime::ModelBundle b = runtime::export_model(q);
    CHECK(log.str().find("wrote") != std::string::npos);
    CHECK(b.metadata.at("source_commit") == "0123abc");
    {
        runtime::ExportRequest clash = q;
        clash.metadata["sequence_run"] = "elsewhere";  // export's own keys cannot be overridden
        CHECK(error_of([&] { runtime::export_model(clash); }).find("--meta key 'sequence_run' is written by export itself") !=
              std::string::npos);
        clash.metadata = {{"tracker_format", "x"}};  // nor the format's reserved keys
        CHECK(error_of([&] { runtime::export_model(clash); }).find("'tracker_format' is reserved") != std::string::npos);
    }
    CHECK(b.metadata.at("sparse_model_crc32") == std::to_string(crc));
    CHECK(b.metadata.count("prior_model_crc32") == 1);
    // The exported file predicts exactly what the run's models predict.
    const Tensor<float> x = real_sparse();
    runtime::StreamingPipeline p1(m.bundle()), p2(runtime::load_model_bundle(q.out));
    CHECK(bit_identical(stream(p1, x), stream(p2, x)));

    // A different sparse encoder in the run's place: the CRC check refuses it (as eval does).
    model::SparseMotionEncoder<float> other(make_config(8, true, 16, 2, 99));
    make_run(odir, other, m.sparse_cfg, "sparse", {}, nlohmann::json::object());
    fs::remove_all(sdir);
    fs::rename(odir, sdir);
    CHECK(error_of([&] { runtime::export_model(q); }).find("is not the one run") != std::string::npos);
    // An explicit --sparse is taken as given.
    q.sparse_dir = sdir.string();
    CHECK_NOTHROW(runtime::export_model(q));
    // The wrong stage for --prior / --seq.
    q.prior_dir = sdir.string();
    CHECK(error_of([&] { runtime::export_model(q); }).find("--prior") != std::string::npos);
    q.prior_dir.clear();
    q.seq_dir = sdir.string();
    CHECK(error_of([&] { runtime::export_model(q); }).find("--seq") != std::string::npos);

    // The No Motion Prior ablation exports without a sparse encoder, and refuses one.
    const Models nmp = make_models(6, 8, false);
    const fs::path ndir = dir / "nmp";
    make_run(ndir, *nmp.seq, nmp.seq_cfg, "seq", {}, nlohmann::json::object());
    runtime::ExportRequest qn;
    qn.seq_dir = ndir.string();
    qn.out = (dir / "nmp.safetensors").string();
    qn.log = &log;
    const runtime::ModelBundle bn = runtime::export_model(qn);
    CHECK(bn.sparse == nullptr);
    qn.sparse_dir = sdir.string();
    CHECK(error_of([&] { runtime::export_model(qn); }).find("No Motion Prior") != std::string::npos);
    fs::remove_all(dir.parent_path());
}
}  // namespace test_runtime_pipeline
