#pragma once
// sparsepose::Error: the one exception type the library throws for bad input, bad shapes and misuse.
// Messages name the operation (or file / field) and the offending values, e.g.
//   "matmul: inner dimensions differ: a [2, 3] and b [4, 5]".
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

namespace sparsepose {

class Error : public std::runtime_error {
public:
    explicit Error(const std::string& what) : std::runtime_error(what) {}
};

namespace detail {
inline void append_all(std::ostringstream&) {}
template <class First, class... Rest>
void append_all(std::ostringstream& os, First&& first, Rest&&... rest) {
    os << std::forward<First>(first);
    append_all(os, std::forward<Rest>(rest)...);
}
}  // namespace detail

// Builds a message from any streamable parts and throws sparsepose::Error.
template <class... Parts>
[[noreturn]] void fail(Parts&&... parts) {
    std::ostringstream os;
    detail::append_all(os, std::forward<Parts>(parts)...);
    throw Error(os.str());
}

}  // namespace sparsepose
