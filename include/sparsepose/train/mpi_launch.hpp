#pragma once
// Was this process started by an MPI launcher (mpirun / mpiexec / srun)? Read from the environment the
// launchers set, without MPI itself, so that a build without MPI can still say "you started me under
// mpirun but I was built without MPI" (docs/distributed.md), and a plain run never calls MPI_Init.
//
//   Open MPI: OMPI_COMM_WORLD_SIZE, OMPI_COMM_WORLD_RANK;  PMIx launchers (Open MPI 5, Slurm): PMIX_RANK;
//   MPICH / Intel MPI (Hydra): PMI_SIZE, PMI_RANK
#include <cstdlib>
#include <string>

namespace sparsepose::train {

struct MpiLaunch {
    bool launched = false;  // one of the variables above is set
    int size = 1;           // the launcher's process count when it says (else 1)
    int rank = 0;
};

inline MpiLaunch detect_mpi_launch() {
    MpiLaunch l;
    auto number = [](const char* name, int& out) {
        const char* v = std::getenv(name);
        if (!v || !*v) return false;
        char* end = nullptr;
        const long x = std::strtol(v, &end, 10);
        if (*end == '\0' && x >= 0 && x < (1L << 30)) out = static_cast<int>(x);
        return true;
    };
    for (const char* s : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE"}) l.launched = number(s, l.size) || l.launched;
    for (const char* r : {"OMPI_COMM_WORLD_RANK", "PMIX_RANK", "PMI_RANK"}) l.launched = number(r, l.rank) || l.launched;
    return l;
}

// The message of a tool without MPI that was started by a launcher.
inline std::string mpi_not_built_message(const MpiLaunch& l) {
    return "this sparsepose was built without MPI but was started by an MPI launcher (" + std::to_string(l.size) +
           " process(es), this is rank " + std::to_string(l.rank) +
           "); install Open MPI (Debian: apt-get install openmpi-bin libopenmpi-dev) and rebuild: CMake finds it "
           "for the tool by itself (or configure with -DSPARSEPOSE_USE_MPI=ON); see docs/distributed.md";
}

}  // namespace sparsepose::train
