# examples (filled in)
# In-tree builds of the examples (each also builds on its own against the installed package:
# cmake -S examples/<name> -B build-<name> -DCMAKE_PREFIX_PATH=<prefix>). consumer/ is built that way only,
# by scripts/test.sh.
add_subdirectory(cpp_stream)
add_subdirectory(replay_amass)
add_subdirectory(c_tracker)
