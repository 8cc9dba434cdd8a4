// The other half of test_umbrella (or of tests_core's one unit, SPARSEPOSE_CORE_TESTS_ONE_UNIT):
// test_two_tu_a.cpp alone is one translation unit with every header, for
// the clang++ and no-OpenMP builds, which need every header to compile but not a second unit (test_two_tu,
// in the g++ build, checks that two such units link).
int two_tu_b_value() { return 7; }
