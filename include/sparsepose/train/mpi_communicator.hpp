#pragma once
// MpiCommunicator: train/communicator.hpp on MPI (MPI_COMM_WORLD), and MpiSession, which calls MPI_Init
// and MPI_Finalize. Only in builds with SPARSEPOSE_USE_MPI (the tool defines it when CMake finds MPI;
// -DSPARSEPOSE_USE_MPI=ON sets it on the library target); without it this header declares nothing.
//
// Collectives: MPI_Allreduce (MPI_SUM) in place, in chunks of at most 2^30 elements (one call for every
// model here); MPI_Allgather of one uint64. The reduction order of MPI_Allreduce is fixed for a given
// process count, message size and process placement, so reruns at the same N are bit-identical.
// A process that dies makes the launcher end the others (Open MPI's default); a fatal error on one
// process calls abort_job() (MPI_Abort), so no process is left waiting in a collective. A process that
// is alive but stuck is caught by the collective timeout (train/collective_watchdog.hpp): a process that
// waits longer than it in one collective prints why and exits (code 2), and the launcher ends the others.
#if defined(SPARSEPOSE_USE_MPI)
#include <mpi.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "collective_watchdog.hpp"
#include "communicator.hpp"

namespace sparsepose::train {

inline constexpr bool kBuiltWithMpi = true;

class MpiCommunicator final : public Communicator {
public:
    MpiCommunicator() {
        MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
        MPI_Comm_size(MPI_COMM_WORLD, &size_);
        watchdog_ = std::make_unique<CollectiveWatchdog>(rank_, size_, [](const std::string& message) {
            std::fprintf(stderr, "sparsepose train: %s\n", message.c_str());
            std::fflush(stderr);
            std::_Exit(2);  // no MPI call from this thread (MPI_THREAD_FUNNELED); the launcher ends the rest
        });
    }
    int rank() const override { return rank_; }
    int size() const override { return size_; }
    void sum(float* x, int64_t n) override { reduce(x, n, MPI_FLOAT); }
    void sum(double* x, int64_t n) override { reduce(x, n, MPI_DOUBLE); }
    std::vector<uint64_t> all_gather(uint64_t v) override {
        std::vector<uint64_t> out(static_cast<size_t>(size_));
        const auto watch = watchdog_->watch("MPI_Allgather");
        check(MPI_Allgather(&v, 1, MPI_UINT64_T, out.data(), 1, MPI_UINT64_T, MPI_COMM_WORLD), "MPI_Allgather");
        return out;
    }
    std::string name() const override {
        char buf[MPI_MAX_LIBRARY_VERSION_STRING];
        int len = 0;
        MPI_Get_library_version(buf, &len);
        std::string s(buf, static_cast<size_t>(len));
        s = s.substr(0, s.find_first_of(",\n"));
        return "MPI (" + s + ")";
    }
    void set_collective_timeout(double seconds) override { watchdog_->set_timeout(seconds); }
    void at_step(int64_t step) override { watchdog_->at_step(step); }
    [[noreturn]] static void abort_job(int code) {
        MPI_Abort(MPI_COMM_WORLD, code);
        std::abort();
    }

private:
    template <class T>
    void reduce(T* x, int64_t n, MPI_Datatype type) {
        constexpr int64_t kChunk = int64_t(1) << 30;
        const auto watch = watchdog_->watch("MPI_Allreduce");
        for (int64_t off = 0; off < n; off += kChunk)
            check(MPI_Allreduce(MPI_IN_PLACE, x + off, static_cast<int>(std::min(kChunk, n - off)), type, MPI_SUM,
                                MPI_COMM_WORLD),
                  "MPI_Allreduce");
    }
    void check(int code, const char* what) const {
        if (code == MPI_SUCCESS) return;
        char buf[MPI_MAX_ERROR_STRING];
        int len = 0;
        MPI_Error_string(code, buf, &len);
        fail(what, " failed on rank ", rank_, ": ", std::string(buf, static_cast<size_t>(len)));
    }
    int rank_ = 0, size_ = 1;
    std::unique_ptr<CollectiveWatchdog> watchdog_;
};

// MPI_Init_thread (FUNNELED: only the main thread calls MPI; OpenMP threads compute in between) for its
// lifetime; MPI_Finalize at the end.
class MpiSession {
public:
    MpiSession() {
        int provided = 0;
        MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided);
        MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);  // errors become sparsepose::Error
    }
    ~MpiSession() { MPI_Finalize(); }
    MpiSession(const MpiSession&) = delete;
    MpiSession& operator=(const MpiSession&) = delete;
};

}  // namespace sparsepose::train
#else
namespace sparsepose::train {
inline constexpr bool kBuiltWithMpi = false;
}  // namespace sparsepose::train
#endif
