#pragma once
// Communicator: the collective operations data-parallel training needs (train/trainer.hpp), as an
// interface, so that the library stays MPI-free. train/mpi_communicator.hpp implements it on MPI (only
// in builds with SPARSEPOSE_USE_MPI); SerialCommunicator is the one-process run (every call a no-op).
//
// Every call is collective: all processes of the run make the same calls in the same order.
//   sum(x, n)        in place: x[i] = the sum of x[i] over the processes (float gradients, double counts)
//   all_gather(v)    the value v of every process, by rank
//   abort_job(msg)   ends every process of the run (after a fatal error on one of them)
// Not collective: set_collective_timeout(seconds) bounds each later wait of this process in a collective
// (0: none; train/collective_watchdog.hpp), at_step(step) tells the bound's message where the run is.
#include <cstdint>
#include <string>
#include <vector>

#include "../core/error.hpp"

namespace sparsepose::train {

class Communicator {
public:
    virtual ~Communicator() = default;
    virtual int rank() const = 0;
    virtual int size() const = 0;
    virtual void sum(float* x, int64_t n) = 0;
    virtual void sum(double* x, int64_t n) = 0;
    virtual std::vector<uint64_t> all_gather(uint64_t v) = 0;
    // A name for messages ("MPI (Open MPI v4.1.4)", "serial").
    virtual std::string name() const = 0;
    virtual void set_collective_timeout(double /*seconds*/) {}
    virtual void at_step(int64_t /*step*/) {}
};

class SerialCommunicator final : public Communicator {
public:
    int rank() const override { return 0; }
    int size() const override { return 1; }
    void sum(float*, int64_t) override {}
    void sum(double*, int64_t) override {}
    std::vector<uint64_t> all_gather(uint64_t v) override { return {v}; }
    std::string name() const override { return "serial"; }
};

// The process's communicator when none is given (a plain run).
inline Communicator& serial_communicator() {
    static SerialCommunicator c;
    return c;
}

// FNV-1a 64 of bytes, continuing from h (the start-up identity hash and the parameter checksum).
inline uint64_t fnv1a64(const void* data, size_t n, uint64_t h = 0xcbf29ce484222325ULL) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (size_t i = 0; i < n; ++i) {
        h ^= p[i];
        h *= 0x100000001b3ULL;
    }
    return h;
}

// Every process must hold the same `value` (e.g. the hash of its config and dataset); otherwise fails on
// every process with a message naming the first rank that differs from rank 0 and `what` it is.
inline void check_same_on_all_ranks(Communicator& comm, uint64_t value, const std::string& what) {
    const std::vector<uint64_t> all = comm.all_gather(value);
    for (size_t r = 1; r < all.size(); ++r)
        if (all[r] != all[0])
            fail("rank ", r, " of ", all.size(), " differs from rank 0 in ", what, " (", std::hex, all[r], " vs ",
                 all[0], std::dec, ")");
}

}  // namespace sparsepose::train
