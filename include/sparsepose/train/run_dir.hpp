#pragma once
// Run directories: what `sparsepose train STAGE --out RUN_DIR` writes, and reading a finished run back.
//
//   RUN_DIR/run.json            stage, identity (fingerprints of the data, the runs and files it depends
//                               on), seed, threads, the paths given (information only), tool version
//   RUN_DIR/config.json         the whole run config as used (model/config.hpp to_json, seed override applied)
//   RUN_DIR/log.jsonl           every loss term of every step and validation (train/logger.hpp)
//   RUN_DIR/curves.svg          the loss curves (train/svg_plot.hpp), rewritten after every epoch
//   RUN_DIR/checkpoint.json + checkpoint-<STEP>.{model,optim}.safetensors   (train/checkpoint.hpp)
//   RUN_DIR/model.safetensors   the final weights, written last (model/model_io.hpp: the config and the
//                               model kind in __metadata__, plus "stage", "steps", "epochs", fingerprints)
//   RUN_DIR/latents.safetensors sequence stage only: the cached sparse latents (train/latent_cache.hpp)
//
// Rules (prepare_run_dir): an existing non-empty RUN_DIR is refused unless --resume (continue it: its
// stage, identity and config must match this invocation) or --force (start over: the directory is
// deleted first, but only when it is a run directory, i.e. holds run.json, so a mistyped --out never
// deletes unrelated files). --resume on a missing or empty directory starts a new run. A run directory
// that never reached its first checkpoint (run.json but neither checkpoint.json nor model.safetensors: a
// run that failed early, e.g. on a config that did not fit in memory) is started over by a rerun, with or
// without --resume (there is nothing to continue).
//
// One process at a time (RunDirLock): `train` holds RUN_DIR/train.lock, an exclusive flock(2) on a file
// holding the owner's pid, for as long as it runs; a second `train` on the same RUN_DIR (with or without
// --resume) is refused naming that pid. The kernel drops the lock when its owner dies, so the lock file
// a killed run leaves behind is stale and taken over by the next run. (On Windows there is no lock.)
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>
#if !defined(_WIN32)
#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>
#endif

#include "../core/error.hpp"
#include "../model/avatarposer.hpp"
#include "../model/model_io.hpp"
#include "../model/motion_prior.hpp"
#include "../model/sequence_model.hpp"
#include "../model/sparse_encoder.hpp"
#include "../model/vae_hmd.hpp"
#include "checkpoint.hpp"
#include "train_config.hpp"

namespace sparsepose::train {

inline constexpr const char* kRunFile = "run.json";
inline constexpr const char* kRunConfigFile = "config.json";
inline constexpr const char* kModelFile = "model.safetensors";
inline constexpr const char* kCurvesFile = "curves.svg";

inline constexpr const char* kRunLockFile = "train.lock";

// The lock of a run directory (see the top). Creates the directory when it is missing (and removes it
// again on release when it is still empty then).
class RunDirLock {
public:
    RunDirLock() = default;
    explicit RunDirLock(const std::string& dir) : dir_(dir), path_(dir + "/" + kRunLockFile) {
        std::error_code ec;
        if (std::filesystem::exists(dir, ec) && !std::filesystem::is_directory(dir, ec))
            fail("--out ", dir, " exists and is not a directory");
        created_dir_ = !std::filesystem::exists(dir, ec);
        std::filesystem::create_directories(dir, ec);
        if (ec) fail("cannot create the run directory ", dir, " (", ec.message(), ")");
#if !defined(_WIN32)
        for (int attempt = 0; attempt < 100; ++attempt) {
            fd_ = ::open(path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
            if (fd_ < 0) fail("cannot create the lock file ", path_, " (", std::strerror(errno), ")");
            if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
                const int err = errno;
                const std::string owner = read_owner();
                ::close(fd_);
                fd_ = -1;
                if (err == EWOULDBLOCK)
                    fail("--out ", dir, " is in use by another sparsepose train process",
                         owner.empty() ? std::string() : " (pid " + owner + ")", "; lock file ", path_,
                         ". Wait for it to finish or stop it; two runs on one directory would mix their files");
                fail("cannot lock ", path_, " (", std::strerror(err), ")");
            }
            // The owner before us may have removed the file between our open() and flock(): then we
            // locked an unlinked file and must try again with the new one.
            struct stat held {}, now {};
            if (::fstat(fd_, &held) == 0 && ::stat(path_.c_str(), &now) == 0 && held.st_ino == now.st_ino &&
                held.st_dev == now.st_dev)
                break;
            ::close(fd_);
            fd_ = -1;
        }
        if (fd_ < 0) fail("cannot lock ", path_, " (the lock file keeps changing)");
        stale_owner_ = read_owner();  // a pid left by a killed run (its lock died with it)
        const std::string text = std::to_string(static_cast<long long>(::getpid())) + "\n";
        if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, text.data(), text.size(), 0) != static_cast<ssize_t>(text.size()))
            fail("cannot write the lock file ", path_, " (", std::strerror(errno), ")");
#endif
    }
    RunDirLock(const RunDirLock&) = delete;
    RunDirLock& operator=(const RunDirLock&) = delete;
    RunDirLock(RunDirLock&& o) noexcept { *this = std::move(o); }
    RunDirLock& operator=(RunDirLock&& o) noexcept {
        if (this != &o) {
            release();
            dir_ = std::move(o.dir_);
            path_ = std::move(o.path_);
            stale_owner_ = std::move(o.stale_owner_);
            fd_ = o.fd_;
            created_dir_ = o.created_dir_;
            o.fd_ = -1;
            o.dir_.clear();
        }
        return *this;
    }
    ~RunDirLock() { release(); }

    bool held() const { return fd_ >= 0; }
    // The pid a previous, dead owner left in the lock file ("" when none).
    const std::string& stale_owner() const { return stale_owner_; }

    // Removes the lock file (while still holding the lock, so no one can lock the old file after us).
    void release() {
#if !defined(_WIN32)
        if (fd_ >= 0) {
            ::unlink(path_.c_str());
            ::close(fd_);
            fd_ = -1;
        }
#endif
        if (created_dir_ && !dir_.empty()) {
            std::error_code ec;
            std::filesystem::remove(dir_, ec);  // only when empty
        }
        dir_.clear();
    }

private:
    std::string read_owner() const {
#if !defined(_WIN32)
        char buf[32] = {};
        const ssize_t n = ::pread(fd_, buf, sizeof buf - 1, 0);
        std::string s(buf, n > 0 ? static_cast<size_t>(n) : 0);
        while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
        return s.find_first_not_of("0123456789") == std::string::npos ? s : std::string();
#else
        return {};
#endif
    }
    std::string dir_, path_, stale_owner_;
    int fd_ = -1;
    bool created_dir_ = false;
};

inline const char* model_kind_of(Stage s) {
    switch (s) {
        case Stage::prior: return model::MotionPrior<float>::kKind;
        case Stage::sparse: return model::SparseMotionEncoder<float>::kKind;
        case Stage::sequence: return model::SequenceModel<float>::kKind;
        case Stage::avatarposer: return model::AvatarPoser<float>::kKind;
        case Stage::vaehmd_pose: return model::VaeHmdPose<float>::kKind;
        case Stage::vaehmd: return model::VaeHmd<float>::kKind;
    }
    return "?";
}

// Missing, or empty but for the lock file.
inline bool dir_is_empty_or_missing(const std::string& dir) {
    std::error_code ec;
    if (!std::filesystem::exists(dir, ec)) return true;
    if (!std::filesystem::is_directory(dir, ec)) fail("--out ", dir, " exists and is not a directory");
    for (const auto& e : std::filesystem::directory_iterator(dir, ec))
        if (e.path().filename() != kRunLockFile) return false;
    return true;
}

// Removes everything in a run directory except the lock file (held by this process).
inline void clear_run_dir(const std::string& dir, const char* why) {
    std::error_code ec;
    std::vector<std::filesystem::path> entries;
    for (const auto& e : std::filesystem::directory_iterator(dir, ec))
        if (e.path().filename() != kRunLockFile) entries.push_back(e.path());
    for (const auto& p : entries) {
        std::filesystem::remove_all(p, ec);
        if (ec) fail(why, ": cannot remove ", p.string(), " (", ec.message(), ")");
    }
}

// Creates or checks RUN_DIR; returns true when an existing run is continued. `run` is the new run.json
// content (its "stage" and "identity" must match an existing run's for --resume); `config` the config.
inline bool prepare_run_dir(const std::string& dir, bool resume, bool force, const nlohmann::json& run,
                            const nlohmann::json& config) {
    if (resume && force) fail("--resume and --force contradict each other (continue the run, or start it over?)");
    const bool fresh = dir_is_empty_or_missing(dir);
    const std::string run_path = dir + "/" + kRunFile;
    if (!fresh) {
        const bool is_run = std::filesystem::exists(run_path);
        const bool never_checkpointed = is_run && !std::filesystem::exists(dir + "/" + kCheckpointManifest) &&
                                        !std::filesystem::exists(dir + "/" + kModelFile);
        if (force) {
            if (!is_run)
                fail("--out ", dir, " exists and is not a sparsepose run directory (no ", kRunFile,
                     "); refusing to delete it with --force");
            clear_run_dir(dir, "--force");
        } else if (never_checkpointed) {
            clear_run_dir(dir, "--out");  // a run that failed before its first checkpoint: nothing to keep
        } else if (resume) {
            if (!is_run) fail("--resume: ", dir, " is not a sparsepose run directory (no ", kRunFile, ")");
            const nlohmann::json old = read_json_file(run_path);
            if (old.value("stage", std::string()) != run.value("stage", std::string()))
                fail("--resume: ", dir, " holds a '", old.value("stage", std::string()), "' run, not a '",
                     run.value("stage", std::string()), "' run");
            if (old.value("identity", nlohmann::json()) != run.at("identity"))
                fail("--resume: the inputs differ from the ones the run in ", dir, " started with (", kRunFile,
                     " identity ", old.value("identity", nlohmann::json()).dump(), ", now ", run.at("identity").dump(),
                     "); use --force to start over");
            const nlohmann::json old_cfg = read_json_file(dir + "/" + kRunConfigFile);
            if (old_cfg != config)
                fail("--resume: the config differs from the one the run in ", dir, " started with (", kRunConfigFile,
                     "); use --force to start over");
            return true;
        } else {
            fail("--out ", dir, " already exists; use --resume to continue that run or --force to start it over");
        }
    }
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec) fail("cannot create the run directory ", dir, " (", ec.message(), ")");
    write_text_atomic(dir + "/" + kRunConfigFile, config.dump(2) + "\n");
    write_text_atomic(run_path, run.dump(2) + "\n");
    return false;
}

// A finished run read back: the path of its model and the config stored in it.
struct RunModel {
    std::string dir, path;
    model::Config config;
    uint32_t crc32 = 0;  // fingerprint of the model file
};

// Opens RUN_DIR/model.safetensors of a finished run of `stage`; `option` names it in messages ("--prior").
inline RunModel open_run(const std::string& dir, Stage stage, const std::string& option) {
    RunModel r;
    r.dir = dir;
    r.path = dir + "/" + kModelFile;
    if (!std::filesystem::exists(r.path)) {
        if (std::filesystem::exists(dir + "/" + kCheckpointManifest))
            fail(option, " ", dir, ": the run is unfinished (no ", kModelFile, " yet; continue it with --resume)");
        if (std::filesystem::is_regular_file(dir))
            fail(option, " ", dir, ": expected a run directory (with ", kModelFile, "), got a file");
        fail(option, " ", dir, ": not a finished run directory (no ", kModelFile, ")");
    }
    const io::WeightsInfo info = io::weights_info(io::SafetensorsFile::open(r.path));
    const std::string kind = model::weights_kind(info);
    if (kind != model_kind_of(stage)) {
        const std::string got = info.metadata.count("stage") ? info.metadata.at("stage") : std::string("?");
        fail(option, " ", dir, " holds a ", kind.empty() ? std::string("model of no known kind") : kind, " (a '", got,
             "' run), expected a ", model_kind_of(stage), " (a '", stage_name(stage), "' run)");
    }
    r.config = model::weights_config(r.path);
    r.crc32 = file_crc32(r.path);
    return r;
}

}  // namespace sparsepose::train
