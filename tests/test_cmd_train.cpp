// `sparsepose train`'s options through the command (tools/cmd_train.hpp): every bad value is a usage
// error naming the option (or the variable) and the value, before any data is read; and the data-parallel
// options are harmless in a plain run (no launcher: the serial communicator).
#include <doctest/doctest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <iostream>
#include <sstream>

#include "../tools/cmd_train.hpp"
#include "test_util.hpp"
#include "train_test_util.hpp"

namespace test_cmd_train {
using namespace sparsepose_test;
using namespace sparsepose;
using namespace train_test;

namespace {
// The usage error's message of `sparsepose train ARGS`, or "" when it raises none.
std::string usage_error(const std::vector<std::string>& argv) {
    std::ostringstream out;
    std::streambuf* old = std::cout.rdbuf(out.rdbuf());
    std::string msg;
    try {
        cli::train_command().run(argv);
    } catch (const cli::UsageError& e) {
        msg = e.what();
    } catch (...) {
        std::cout.rdbuf(old);
        throw;
    }
    std::cout.rdbuf(old);
    return msg;
}
}  // namespace

TEST_CASE("cli: train's option errors name the option and the value") {
    const std::string cfg = kRepo + "/configs/tiny.json";
    const std::vector<std::string> base = {"prior", "--config", cfg, "--data", "no-such-dir", "--out", "no-such-run"};
    auto with = [&](std::vector<std::string> extra) {
        std::vector<std::string> a = base;
        a.insert(a.end(), extra.begin(), extra.end());
        return a;
    };
    CHECK(has(usage_error(with({"--collective-timeout", "soon"})),
              "--collective-timeout must be a number of seconds >= 0 (0: no bound), got 'soon'"));
    CHECK(has(usage_error(with({"--collective-timeout", "-5"})), "got '-5'"));
    CHECK(has(usage_error(with({"--collective-timeout", "10s"})), "got '10s'"));
    CHECK(has(usage_error(with({"--collective-timeout"})), "option --collective-timeout needs a value"));
    CHECK(has(usage_error(with({"--checksum-every", "0"})), "--checksum-every must be a positive integer"));
    CHECK(has(usage_error(with({"--threads", "0"})), "--threads must be a positive integer, got 0"));
    CHECK(has(usage_error(with({"--max-steps", "0"})), "--max-steps must be a positive integer, got 0"));
    ::setenv("SPARSEPOSE_TEST_FAULT", "hang:1:3", 1);
    CHECK(has(usage_error(base), "SPARSEPOSE_TEST_FAULT must be kill:RANK:STEP, perturb:RANK:STEP or stall:RANK:STEP, got 'hang:1:3'"));
    ::unsetenv("SPARSEPOSE_TEST_FAULT");
}

TEST_CASE("cli: --collective-timeout in a plain run (one process) trains as without it") {
    const std::string dir = tmp_dir("cmd_train_timeout");
    const std::string data = tiny_dataset(dir);
    const std::string cfg = kRepo + "/configs/tiny.json";
    for (const char* t : {"0", "0.5"})
        CHECK(usage_error({"prior", "--config", cfg, "--data", data, "--out", dir + "/run" + t, "--threads", "1", "--quiet",
                           "--collective-timeout", t}) == "");
    const auto bytes = [](const std::string& p) {
        std::ifstream in(p, std::ios::binary);
        return std::string(std::istreambuf_iterator<char>(in), {});
    };
    const std::string a = bytes(dir + "/run0/model.safetensors");
    CHECK(!a.empty());
    CHECK(a == bytes(dir + "/run0.5/model.safetensors"));
}

}  // namespace test_cmd_train
