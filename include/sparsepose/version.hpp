#pragma once
// The single source of the version number; CMakeLists.txt reads these three lines.
#define SPARSEPOSE_VERSION_MAJOR 0  // NOLINT(modernize-macro-to-enum)
#define SPARSEPOSE_VERSION_MINOR 1  // NOLINT(modernize-macro-to-enum)
#define SPARSEPOSE_VERSION_PATCH 0  // NOLINT(modernize-macro-to-enum)

namespace sparsepose {
inline constexpr const char* version_string() { return "0.1.0"; }
}  // namespace sparsepose
