#pragma once
// Small helpers shared by the subcommands of the `sparsepose` tool.
//
// Exit codes (documented in README.md):
//   0  success
//   1  a check failed (gradcheck, fixtures, a comparison)
//   2  bad usage or bad input (unknown option, missing file, malformed data)
#include <cstdlib>
#include <functional>
#include <iostream>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace sparsepose::cli {

inline constexpr int kExitOk = 0;
inline constexpr int kExitCheckFailed = 1;
inline constexpr int kExitUsage = 2;

// Thrown for bad usage; main() prints it with the subcommand's usage line and exits 2.
struct UsageError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

// Parses "--name value", "--name=value" and "--flag" options plus positionals.
// `value_options` take a value, `flag_options` do not; repeated value options are kept in order.
class Args {
public:
    Args(const std::vector<std::string>& argv, const std::vector<std::string>& value_options,
         const std::vector<std::string>& flag_options) {
        for (size_t i = 0; i < argv.size(); ++i) {
            const std::string& a = argv[i];
            if (a.size() > 2 && a[0] == '-' && a[1] == '-') {
                std::string name = a.substr(2), value;
                bool has_eq = false;
                if (auto eq = name.find('='); eq != std::string::npos) {
                    value = name.substr(eq + 1);
                    name = name.substr(0, eq);
                    has_eq = true;
                }
                if (contains(value_options, name)) {
                    if (!has_eq) {
                        if (i + 1 >= argv.size()) throw UsageError("option --" + name + " needs a value");
                        value = argv[++i];
                    }
                    values_[name].push_back(value);
                } else if (contains(flag_options, name)) {
                    if (has_eq) throw UsageError("option --" + name + " takes no value");
                    flags_[name] = true;
                } else {
                    throw UsageError("unknown option --" + name);
                }
            } else {
                positional_.push_back(a);
            }
        }
    }
    bool flag(const std::string& name) const { return flags_.count(name) != 0; }
    std::optional<std::string> value(const std::string& name) const {
        auto it = values_.find(name);
        if (it == values_.end()) return std::nullopt;
        return it->second.back();
    }
    std::string value_or(const std::string& name, const std::string& fallback) const {
        auto v = value(name);
        return v ? *v : fallback;
    }
    std::string required(const std::string& name) const {
        auto v = value(name);
        if (!v) throw UsageError("missing required option --" + name);
        return *v;
    }
    std::vector<std::string> all(const std::string& name) const {
        auto it = values_.find(name);
        return it == values_.end() ? std::vector<std::string>{} : it->second;
    }
    long long integer(const std::string& name, long long fallback) const {
        auto v = value(name);
        if (!v) return fallback;
        char* end = nullptr;
        long long x = std::strtoll(v->c_str(), &end, 10);
        if (v->empty() || *end != '\0') throw UsageError("option --" + name + " needs an integer, got '" + *v + "'");
        return x;
    }
    double number(const std::string& name, double fallback) const {
        auto v = value(name);
        if (!v) return fallback;
        char* end = nullptr;
        double x = std::strtod(v->c_str(), &end);
        if (v->empty() || *end != '\0') throw UsageError("option --" + name + " needs a number, got '" + *v + "'");
        return x;
    }
    const std::vector<std::string>& positional() const { return positional_; }

private:
    static bool contains(const std::vector<std::string>& v, const std::string& s) {
        for (const auto& x : v)
            if (x == s) return true;
        return false;
    }
    std::map<std::string, std::vector<std::string>> values_;
    std::map<std::string, bool> flags_;
    std::vector<std::string> positional_;
};

// One subcommand: name, one-line summary, full help text, and its entry point.
struct Command {
    std::string name;
    std::string summary;
    std::string help;
    std::function<int(const std::vector<std::string>&)> run;
};

inline bool wants_help(const std::vector<std::string>& args) {
    for (const auto& a : args)
        if (a == "--help" || a == "-h") return true;
    return false;
}

}  // namespace sparsepose::cli
