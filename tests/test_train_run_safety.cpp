// Run directories are safe (issue 13 item 3) and the training files are checked where they enter:
//  - the RUN_DIR lock: a second process is refused naming the owner's pid; a killed owner's stale lock is
//    taken over (real processes: fork(2));
//  - a run that failed before its first checkpoint does not block a plain rerun;
//  - a full disk (an injected write failure: RLIMIT_FSIZE makes write(2) fail with EFBIG, as ENOSPC would)
//    while writing a checkpoint manifest, a weights file or a dataset: a clear error and the previous
//    file intact; with root, the same on a real 64 KiB tmpfs;
//  - an edited checkpoint step (the manifest's checksum), a NaN in a checkpoint, a CLIP file for other data.
#include <doctest/doctest.h>

#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <sparsepose/data/dataset_writer.hpp>
#include <sparsepose/io/safetensors.hpp>
#include <sparsepose/io/safetensors_writer.hpp>
#include <sparsepose/model/clip_targets.hpp>
#include <sparsepose/train/checkpoint.hpp>
#include <sparsepose/train/run_dir.hpp>
#include <sparsepose/train/train.hpp>
#include <sstream>
#include <string>
#include <sys/mount.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include "train_test_util.hpp"

namespace test_train_run_safety {

namespace fs = std::filesystem;
using train_test::error_of;
using train_test::has;

// Runs `f` with writes beyond `bytes` per file failing (RLIMIT_FSIZE; SIGXFSZ ignored so write(2) returns
// EFBIG), then restores the limit and the signal.
template <class F>
void with_file_size_limit(rlim_t bytes, F&& f) {
    rlimit old{};
    REQUIRE(getrlimit(RLIMIT_FSIZE, &old) == 0);
    auto* prev = std::signal(SIGXFSZ, SIG_IGN);
    rlimit lim = old;
    lim.rlim_cur = bytes;
    REQUIRE(setrlimit(RLIMIT_FSIZE, &lim) == 0);
    try {
        f();
    } catch (...) {
        setrlimit(RLIMIT_FSIZE, &old);
        std::signal(SIGXFSZ, prev);
        throw;
    }
    setrlimit(RLIMIT_FSIZE, &old);
    std::signal(SIGXFSZ, prev);
}

inline std::string bytes_of(const std::string& path) { return train_test::read_bytes(path); }

// A child process that takes the lock of `dir`, reports through a pipe, and sleeps until killed.
inline pid_t child_holding_lock(const std::string& dir) {
    int fds[2];
    REQUIRE(pipe(fds) == 0);
    const pid_t pid = fork();
    REQUIRE(pid >= 0);
    if (pid == 0) {
        close(fds[0]);
        try {
            sparsepose::train::RunDirLock lock(dir);
            (void)!write(fds[1], "1", 1);
            for (;;) pause();
        } catch (...) {
            (void)!write(fds[1], "0", 1);
        }
        _exit(0);
    }
    close(fds[1]);
    char c = 0;
    REQUIRE(read(fds[0], &c, 1) == 1);
    close(fds[0]);
    REQUIRE(c == '1');
    return pid;
}

}  // namespace test_train_run_safety

TEST_CASE("run dir: a second process on one RUN_DIR is refused naming the owner; a dead owner's lock is taken over") {
    using namespace test_train_run_safety;
    const std::string dir = train_test::tmp_dir("lock") + "/run";
    const pid_t owner = child_holding_lock(dir);
    const std::string e = error_of([&] { sparsepose::train::RunDirLock second(dir); });
    CHECK(has(e, "--out " + dir + " is in use by another sparsepose train process (pid " + std::to_string(owner) + ")"));
    // train() itself (with --resume too) is refused before touching the directory.
    std::ostringstream out;
    const std::string cfg = train_test::tiny_config(fs::path(dir).parent_path().string(), "cfg");
    const std::string data = train_test::tiny_dataset(fs::path(dir).parent_path().string());
    sparsepose::train::TrainOptions o = train_test::options(sparsepose::train::Stage::prior, cfg, data, dir, out);
    o.resume = true;
    CHECK(has(error_of([&] { sparsepose::train::run(o); }), "is in use by another sparsepose train process"));
    // SIGKILL: the lock dies with its owner; the lock file (with the dead pid) stays and is taken over.
    kill(owner, SIGKILL);
    waitpid(owner, nullptr, 0);
    REQUIRE(fs::exists(dir + "/train.lock"));
    {
        sparsepose::train::RunDirLock taken(dir);
        CHECK(taken.held());
        CHECK(taken.stale_owner() == std::to_string(owner));
        std::ifstream in(dir + "/train.lock");
        std::string pid;
        in >> pid;
        CHECK(pid == std::to_string(getpid()));
        // The same process locking again through another descriptor is refused too (flock is per open file).
        CHECK(has(error_of([&] { sparsepose::train::RunDirLock again(dir); }), "is in use"));
    }
    CHECK_FALSE(fs::exists(dir + "/train.lock"));  // released: removed
}

TEST_CASE("run dir: a run that failed before its first checkpoint does not block a plain rerun") {
    using namespace test_train_run_safety;
    const std::string dir = train_test::tmp_dir("failed_early") + "/run";
    const nlohmann::json run = {{"stage", "prior"}, {"identity", {{"dataset_crc32", 1}}}};
    const nlohmann::json cfg = {{"a", 1}};
    sparsepose::train::RunDirLock lock(dir);
    CHECK_FALSE(sparsepose::train::prepare_run_dir(dir, false, false, run, cfg));
    std::ofstream(dir + "/log.jsonl") << "{}\n";
    // The process failed here (an allocation, a bad CLIP file, ...). The rerun, with another config:
    CHECK_FALSE(sparsepose::train::prepare_run_dir(dir, false, false, run, {{"a", 2}}));
    CHECK_FALSE(fs::exists(dir + "/log.jsonl"));
    CHECK(sparsepose::train::read_json_file(dir + "/config.json")["a"] == 2);
    // With a checkpoint the directory holds a real run: refused as before.
    std::ofstream(dir + "/checkpoint.json") << "{}";
    CHECK(has(error_of([&] { sparsepose::train::prepare_run_dir(dir, false, false, run, cfg); }), "already exists; use --resume"));
}

TEST_CASE("disk full: a checkpoint manifest, a weights file and a dataset fail clearly and leave the previous file intact") {
    using namespace test_train_run_safety;
    const std::string dir = train_test::tmp_dir("disk_full");
    // The manifest (write_text_atomic).
    const std::string manifest = dir + "/checkpoint.json";
    sparsepose::train::write_text_atomic(manifest, "old\n");
    const std::string big(1 << 20, 'x');
    with_file_size_limit(4096, [&] {
        const std::string e = error_of([&] { sparsepose::train::write_text_atomic(manifest, big); });
        CHECK(has(e, "write error on '" + manifest + ".tmp' (disk full?)"));
    });
    CHECK(bytes_of(manifest) == "old\n");
    CHECK_FALSE(fs::exists(manifest + ".tmp"));
    // A weights file (model.safetensors, checkpoint-*.safetensors, the optimizer state).
    const std::string weights = dir + "/model.safetensors";
    {
        sparsepose::io::SafetensorsWriter w;
        sparsepose::Tensor<float> small(sparsepose::Shape{4});
        w.add("x", small);
        w.write(weights);
    }
    const std::string before = bytes_of(weights);
    with_file_size_limit(4096, [&] {
        sparsepose::io::SafetensorsWriter w;
        sparsepose::Tensor<float> large(sparsepose::Shape{100000});
        w.add("x", large);
        CHECK(has(error_of([&] { w.write(weights); }), "write error on '" + weights + ".tmp' (disk full?); the previous file is unchanged"));
    });
    CHECK(bytes_of(weights) == before);
    // A dataset (the writer behind `prepare`): the old dataset.json / sequences.bin stay.
    const std::string ds = dir + "/ds";
    fs::create_directories(ds);
    std::ofstream(ds + "/dataset.json") << "old index";
    with_file_size_limit(4096, [&] {
        const std::string e = error_of([&] {
            sparsepose::data::DatasetWriter w(ds, nlohmann::json::object());
            sparsepose::data::SequenceRecord r;
            r.name = "s";
            r.split = "train";
            r.frames = 1000;
            r.fps = 30;
            std::vector<float> v(1000 * 54);
            w.add(r, {{"sparse", {1000, 54}, v.data()}});
            w.finish();
        });
        CHECK(has(e, "dataset: error while writing '" + ds + "/sequences.bin.part' (disk full?)"));
    });
    CHECK(bytes_of(ds + "/dataset.json") == "old index");
    CHECK_FALSE(fs::exists(ds + "/sequences.bin.part"));
}

TEST_CASE("disk full: a real 64 KiB tmpfs (root only; skipped otherwise)") {
    using namespace test_train_run_safety;
    const std::string dir = train_test::tmp_dir("tmpfs");
    if (geteuid() != 0 || mount("tmpfs", dir.c_str(), "tmpfs", 0, "size=64k") != 0) {
        MESSAGE("tmpfs not mountable here (needs root): skipped; the RLIMIT_FSIZE case above covers the write path");
        return;
    }
    const std::string manifest = dir + "/checkpoint.json";
    sparsepose::train::write_text_atomic(manifest, "old\n");
    const std::string e = error_of([&] { sparsepose::train::write_text_atomic(manifest, std::string(1 << 20, 'x')); });
    CHECK(has(e, "(disk full?)"));
    CHECK(bytes_of(manifest) == "old\n");
    umount(dir.c_str());
}

TEST_CASE("checkpoints: an edited step fails the manifest checksum; a NaN in a checkpoint names the file") {
    using namespace test_train_run_safety;
    using namespace sparsepose::train;
    const std::string dir = train_test::tmp_dir("ckpt_edit");
    const std::string data = train_test::tiny_dataset(dir);
    const std::string cfg = train_test::tiny_config(dir, "cfg", [](nlohmann::json& j) {
        j["train"]["prior"]["epochs"] = 2;
        j["train"]["prior"]["checkpoint_every"] = 2;
    });
    std::ostringstream out;
    TrainOptions o = train_test::options(Stage::prior, cfg, data, dir + "/run", out);
    o.max_steps = 5;  // "killed" after step 5; the last checkpoint is at step 4
    run(o);
    const std::string manifest = dir + "/run/checkpoint.json";
    const std::string good = bytes_of(manifest);
    nlohmann::json j = nlohmann::json::parse(good);
    REQUIRE(j["step"] == 4);
    // Edited step: refused on resume.
    j["step"] = 2;
    std::ofstream(manifest) << j.dump(1);
    o.max_steps = 0;
    o.resume = true;
    CHECK(has(error_of([&] { run(o); }), "checkpoint.json: the checksum does not match the content"));
    // Step edited AND checksum recomputed: the model file still says step 4.
    j["checksum"] = manifest_checksum(j);
    std::ofstream(manifest) << j.dump(1);
    CHECK(has(error_of([&] { run(o); }), "written at step '4', but checkpoint.json says step 2"));
    std::ofstream(manifest) << good;
    // A NaN inside the checkpoint's model weights (the bytes of its first tensor).
    const std::string model_file = dir + "/run/" + j["model_file"].get<std::string>();
    const sparsepose::io::SafetensorsFile f = sparsepose::io::SafetensorsFile::open(model_file);
    const sparsepose::io::TensorEntry& e0 = f.entries().at(0);
    std::string bytes = bytes_of(model_file);
    uint64_t header = 0;
    std::memcpy(&header, bytes.data(), 8);
    REQUIRE(e0.dtype == sparsepose::io::DType::F32);
    const float nan = std::numeric_limits<float>::quiet_NaN();
    std::memcpy(&bytes[8 + header + e0.begin], &nan, 4);
    std::ofstream(model_file, std::ios::binary) << bytes;
    CHECK(has(error_of([&] { run(o); }), model_file + ": tensor '" + e0.name + "' element 0 is nan"));
}

TEST_CASE("CLIP targets that match no window of the dataset are refused (the CLIP losses would be 0)") {
    using namespace test_train_run_safety;
    using namespace sparsepose;
    const std::string dir = train_test::tmp_dir("clip_mismatch");
    const std::string data = train_test::tiny_dataset(dir);
    const std::string cfg = train_test::tiny_config(dir, "cfg", [](nlohmann::json& j) {
        j["train"]["prior"]["epochs"] = 1;
        j["train"]["prior"]["window_stride"] = 3;
        j["loss"]["clip_text"] = 0.5;
    });
    auto clip_with = [&](const std::vector<model::ClipWindow>& windows) {
        Tensor<float> text(Shape{static_cast<int64_t>(windows.size()), 16});
        for (int64_t i = 0; i < text.numel(); ++i) text[i] = 1.0f;
        model::write_clip_targets(dir + "/clip.safetensors", windows, text, Tensor<float>(), "ones for a test");
        std::ostringstream out;
        train::TrainOptions o = train_test::options(train::Stage::prior, cfg, data, dir + "/run", out);
        o.force = fs::exists(dir + "/run/run.json");
        o.clip_path = dir + "/clip.safetensors";
        o.max_steps = 1;
        return error_of([&] { train::run(o); });
    };
    const data::Dataset ds = data::Dataset::open(data);
    const std::string seq = ds.record(ds.indices("train").at(0)).name;
    CHECK(has(clip_with({{"other_dataset/x.npz", 5}}), "names sequence 'other_dataset/x.npz', which is not in the dataset"));
    CHECK(has(clip_with({{seq, 100000}}), "ends at frame 100000 but sequence"));
    CHECK(has(clip_with({{seq, 4}}), "none of its 1 windows is a training window"));  // off the stride-3 grid
    CHECK(clip_with({{seq, 3}}).empty());
}
