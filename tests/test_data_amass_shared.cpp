// Every AMASS SMPL+H file of the extra data (amass_smplh/) and every sequence of its MoSh pack load, and
// the SMPL-X file is rejected (runs when the extra data are present; a "long" test because it reads 65 MB).
// Counts from the extra data's provenance notes (32 files, 137.7 s; pack 366 sequences, 107839 rows, 902.06 s).
#include <doctest/doctest.h>

#include <algorithm>
#include <filesystem>
#include <sparsepose/data/amass.hpp>
#include <string>
#include "test_util.hpp"

namespace test_data_amass_shared {
using namespace sparsepose_test;

using namespace sparsepose;
using namespace sparsepose::data;
namespace fs = std::filesystem;

namespace {
const std::string kShared = extra_data_dir().value_or(fs::path("no-extra-data")).string();
}

TEST_CASE("extra data: every SMPL+H file loads") {
    if (!fs::exists(kShared + "/amass_smplh")) {
        MESSAGE("the extra data are not present, skipped");
        return;
    }
    std::vector<std::string> files;
    for (const auto& e : fs::directory_iterator(kShared + "/amass_smplh"))
        if (e.path().extension() == ".npz") files.push_back(e.path().string());
    std::sort(files.begin(), files.end());
    CHECK(files.size() == 32);
    double seconds = 0;
    for (const auto& path : files) {
        CAPTURE(path);
        CHECK(inspect_amass(path).kind == AmassFileKind::smplh);
        Motion m = load_amass(path);
        CHECK(m.betas.size() == 16);
        CHECK((m.fps == 60.0 || m.fps == 120.0));
        seconds += static_cast<double>(m.frames()) / m.fps;
    }
    CHECK(seconds == doctest::Approx(137.7).epsilon(0.001));
}

TEST_CASE("extra data: every MoSh pack sequence loads") {
    const std::string pack_path = kShared + "/mosh_smpl/sup_history_smpl_qpose_pack.npz";
    if (!fs::exists(pack_path)) return;
    MoshPack pack(pack_path, "mosh_smpl/sup_history_smpl_qpose_pack.npz");
    REQUIRE(pack.size() == 366);
    int64_t rows = 0;
    double seconds = 0;
    for (int64_t i = 0; i < pack.size(); ++i) {
        Motion m = pack.sequence(i);
        rows += m.frames();
        seconds += static_cast<double>(m.frames()) / m.fps;
    }
    CHECK(rows == 107839);
    CHECK(seconds == doctest::Approx(902.06).epsilon(0.0001));
}

TEST_CASE("extra data: the SMPL-X file is rejected") {
    const std::string path = kShared + "/amass_smplx/human_body_prior_v0__amass_sample_smplx.npz";
    if (!fs::exists(path)) return;
    CHECK_THROWS_WITH_AS(load_amass(path), doctest::Contains("an SMPL-X file (poses [1000, 165]"), Error);
}
}  // namespace test_data_amass_shared
