# One source file per subcommand (tools/commands.hpp). With SPARSEPOSE_UNITY_BUILD (the default) they are
# compiled as two translation units of related commands: the commands share most of the library's
# templates, and every unit instantiates and compiles what it uses again, so two units build the tool in
# far less CPU time than ten while still using both cores. OFF: one unit per subcommand (quicker
# rebuilds while working on one command). SPARSEPOSE_TOOL_UNITS=1 compiles the whole tool as one unit: less
# CPU time again (the library's headers cost about 50 CPU-seconds per unit before any command is compiled),
# for builds whose other targets already keep both cores busy (scripts/test.sh's g++ leg).
set(SPARSEPOSE_TOOL_UNITS 2 CACHE STRING "Translation units of the tool in unity builds: 2 (related commands) or 1")
if(NOT SPARSEPOSE_TOOL_UNITS MATCHES "^[12]$")
  message(FATAL_ERROR "SPARSEPOSE_TOOL_UNITS must be 1 or 2, got '${SPARSEPOSE_TOOL_UNITS}'")
endif()
set(_sp_tool_groups
  training  cmd_demo.cpp cmd_train.cpp cmd_eval.cpp cmd_gradcheck.cpp cmd_fixtures.cpp
  data      sparsepose.cpp cmd_prepare.cpp cmd_fk.cpp cmd_export.cpp cmd_track.cpp cmd_devices.cpp cmd_view.cpp)
set(_sp_tool_sources)
foreach(_item ${_sp_tool_groups})
  if(_item MATCHES "\\.cpp$")
    list(APPEND _sp_tool_sources ${_item})
    if(SPARSEPOSE_TOOL_UNITS EQUAL 1)
      set_source_files_properties(${_item} PROPERTIES UNITY_GROUP tool)
    else()
      set_source_files_properties(${_item} PROPERTIES UNITY_GROUP ${_sp_group})
    endif()
  else()
    set(_sp_group ${_item})
  endif()
endforeach()
add_executable(sparsepose_tool ${_sp_tool_sources})
if(SPARSEPOSE_UNITY_BUILD)
  set_target_properties(sparsepose_tool PROPERTIES UNITY_BUILD ON UNITY_BUILD_MODE GROUP)
endif()
set_target_properties(sparsepose_tool PROPERTIES OUTPUT_NAME sparsepose)
target_link_libraries(sparsepose_tool PRIVATE sparsepose_dev)
# MPI (data-parallel `mpirun -np N sparsepose train`, docs/distributed.md): used when found, unless
# -DSPARSEPOSE_TOOL_MPI=OFF; the library target is linked with it only under -DSPARSEPOSE_USE_MPI=ON.
set(SPARSEPOSE_TOOL_HAS_MPI ${SPARSEPOSE_USE_MPI})
if(SPARSEPOSE_TOOL_MPI AND NOT SPARSEPOSE_USE_MPI)
  find_package(MPI QUIET COMPONENTS CXX)
  if(MPI_CXX_FOUND)
    target_link_libraries(sparsepose_tool PRIVATE MPI::MPI_CXX)
    target_compile_definitions(sparsepose_tool PRIVATE SPARSEPOSE_USE_MPI=1)
    set(SPARSEPOSE_TOOL_HAS_MPI ON)
  endif()
endif()
set(SPARSEPOSE_TOOL_HAS_MPI ${SPARSEPOSE_TOOL_HAS_MPI} PARENT_SCOPE)
message(STATUS "sparsepose tool: MPI ${SPARSEPOSE_TOOL_HAS_MPI}")
install(TARGETS sparsepose_tool RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

if(SPARSEPOSE_BUILD_TESTS AND SPARSEPOSE_TOOL_HAS_MPI)
  # Data-parallel training under mpirun against one process, and its failure paths (tests/mpi_train_check.cpp;
  # label "mpi": only builds whose tool has MPI register them, the g++ leg of scripts/test.sh).
  if(MPIEXEC_EXECUTABLE)
    set(SPARSEPOSE_MPIRUN ${MPIEXEC_EXECUTABLE})
  else()
    find_program(SPARSEPOSE_MPIRUN NAMES mpirun mpiexec REQUIRED)
  endif()
  add_executable(mpi_train_check ${PROJECT_SOURCE_DIR}/tests/mpi_train_check.cpp)
  target_link_libraries(mpi_train_check PRIVATE sparsepose_dev)
  foreach(_scenario equal uneven kill diverge stall mismatch small_batch)
    add_test(NAME mpi_train_${_scenario} COMMAND mpi_train_check $<TARGET_FILE:sparsepose_tool> ${SPARSEPOSE_MPIRUN}
             ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/mpi_${_scenario} ${_scenario})
    set_tests_properties(mpi_train_${_scenario} PROPERTIES LABELS mpi TIMEOUT 600 RUN_SERIAL TRUE)
  endforeach()
endif()

if(SPARSEPOSE_BUILD_TESTS)
  # The whole table runs once per build in tests/test_gradcheck_table.cpp; here the command itself, on a few rows.
  add_test(NAME tool_gradcheck COMMAND sparsepose_tool gradcheck --filter layer_norm --json ${CMAKE_CURRENT_BINARY_DIR}/gradcheck.json)
  set_tests_properties(tool_gradcheck PROPERTIES LABELS unit PASS_REGULAR_EXPRESSION "layer_norm")
  add_test(NAME tool_gradcheck_filter_nothing COMMAND sparsepose_tool gradcheck --filter no_such_op_zz)
  set_tests_properties(tool_gradcheck_filter_nothing PROPERTIES LABELS unit WILL_FAIL TRUE)
  add_test(NAME tool_version COMMAND sparsepose_tool --version)
  set_tests_properties(tool_version PROPERTIES LABELS unit PASS_REGULAR_EXPRESSION "sparsepose [0-9]+\\.[0-9]+")
  add_test(NAME tool_unknown_command COMMAND sparsepose_tool no-such-command)
  set_tests_properties(tool_unknown_command PROPERTIES LABELS unit WILL_FAIL TRUE)
  # sparsepose fk: bad arguments exit non-zero (the exit-2 paths and the reference checks are in tests/test_cmd_fk.cpp).
  add_test(NAME tool_fk_stride_zero COMMAND sparsepose_tool fk ${PROJECT_SOURCE_DIR}/data/amass_smplh/skel__CMU_01_01.npz
           --stride 0 --out fk_unused.npy)
  set_tests_properties(tool_fk_stride_zero PROPERTIES LABELS unit WILL_FAIL TRUE)
  add_test(NAME tool_fk_past_end COMMAND sparsepose_tool fk ${PROJECT_SOURCE_DIR}/data/amass_smplh/skel__CMU_01_01.npz
           --first 2751 --out fk_unused.npy)
  set_tests_properties(tool_fk_past_end PROPERTIES LABELS unit WILL_FAIL TRUE)
  # Fixture parity (sparsepose fixtures): every case (layers, functional ops, rot6d, optimizers) in double and
  # float through the command. (The doctest suites run the same cases in-process in every build: tests_nn,
  # tests_core, tests_body, tests_tools.)
  add_test(NAME tool_fixtures_all COMMAND sparsepose_tool fixtures ${PROJECT_SOURCE_DIR}/tests/data/fixtures/torch --dtype both)
  set_tests_properties(tool_fixtures_all PROPERTIES LABELS unit)
  add_test(NAME tool_fixtures_empty_dir COMMAND sparsepose_tool fixtures ${PROJECT_SOURCE_DIR}/tests/data/fixtures/empty)
  set_tests_properties(tool_fixtures_empty_dir PROPERTIES LABELS unit PASS_REGULAR_EXPRESSION "no \\*\\.safetensors file")
  # sparsepose prepare: the default split of the bundled data (Release only: it reads all 65 MB), and usage errors.
  add_test(NAME tool_prepare_default_split COMMAND sparsepose_tool prepare --input ${PROJECT_SOURCE_DIR}/data
           --split ${PROJECT_SOURCE_DIR}/data/splits/default.json --out ${CMAKE_CURRENT_BINARY_DIR}/prepared_default --quiet)
  set_tests_properties(tool_prepare_default_split PROPERTIES LABELS long
                       PASS_REGULAR_EXPRESSION "prepared 398 sequences \\(351 train, 17 validation, 30 test\\)")
  add_test(NAME tool_prepare_bad_fps COMMAND sparsepose_tool prepare --input ${PROJECT_SOURCE_DIR}/data
           --split ${PROJECT_SOURCE_DIR}/data/splits/default.json --out ${CMAKE_CURRENT_BINARY_DIR}/prepared_x --fps -3)
  set_tests_properties(tool_prepare_bad_fps PROPERTIES LABELS unit PASS_REGULAR_EXPRESSION "--fps must be positive")
  add_test(NAME tool_prepare_no_split_file COMMAND sparsepose_tool prepare --input ${PROJECT_SOURCE_DIR}/data
           --split ${PROJECT_SOURCE_DIR}/data/splits/no_such.json --out ${CMAKE_CURRENT_BINARY_DIR}/prepared_x)
  set_tests_properties(tool_prepare_no_split_file PROPERTIES LABELS unit
                       PASS_REGULAR_EXPRESSION "split .*no_such.json: cannot open the file")
  # sparsepose demo --quick: the whole pipeline in about a minute; checks the files and the metrics.json keys.
  add_test(NAME demo_quick COMMAND ${CMAKE_COMMAND} -DTOOL=$<TARGET_FILE:sparsepose_tool> -DSRC=${PROJECT_SOURCE_DIR}
           -DOUT=${CMAKE_CURRENT_BINARY_DIR}/demo_quick -P ${PROJECT_SOURCE_DIR}/tests/demo_quick_check.cmake)
  set_tests_properties(demo_quick PROPERTIES LABELS long TIMEOUT 900)
  # sparsepose demo: usage errors (refused before anything is prepared or trained).
  add_test(NAME tool_demo_bad_jobs COMMAND sparsepose_tool demo --jobs 0 --out demo_bad_jobs)
  set_tests_properties(tool_demo_bad_jobs PROPERTIES LABELS unit PASS_REGULAR_EXPRESSION "--jobs must be between 1 and 64")
  add_test(NAME tool_demo_jobs_not_integer COMMAND sparsepose_tool demo --jobs two --out demo_bad_jobs)
  set_tests_properties(tool_demo_jobs_not_integer PROPERTIES LABELS unit PASS_REGULAR_EXPRESSION "option --jobs needs an integer, got 'two'")
  # sparsepose eval: usage errors.
  add_test(NAME tool_eval_no_run COMMAND sparsepose_tool eval --data nowhere)
  set_tests_properties(tool_eval_no_run PROPERTIES LABELS unit PASS_REGULAR_EXPRESSION "missing required option --run")
  add_test(NAME tool_eval_bad_run COMMAND sparsepose_tool eval --run no_such_run_dir --data ${PROJECT_SOURCE_DIR}/tests/data)
  set_tests_properties(tool_eval_bad_run PROPERTIES LABELS unit WILL_FAIL TRUE)
  # sparsepose export: usage and input errors (the bundle itself: tests/test_runtime_pipeline.cpp).
  add_test(NAME tool_export_no_seq COMMAND sparsepose_tool export --out model.safetensors)
  set_tests_properties(tool_export_no_seq PROPERTIES LABELS unit PASS_REGULAR_EXPRESSION "missing required option --seq")
  add_test(NAME tool_export_bad_run COMMAND sparsepose_tool export --seq no_such_run_dir --out model.safetensors)
  set_tests_properties(tool_export_bad_run PROPERTIES LABELS unit PASS_REGULAR_EXPRESSION "--seq no_such_run_dir: not a finished run directory")
  # sparsepose view: the page in headless chromium (docs/viewer.md; -DSPARSEPOSE_BROWSER_TESTS=OFF leaves it out,
  # SPARSEPOSE_SKIP_BROWSER_TESTS=1 skips it outside CI), and the input errors.
  if(SPARSEPOSE_BROWSER_TESTS)
    add_test(NAME tool_view_browser COMMAND bash ${PROJECT_SOURCE_DIR}/tests/viewer_browser_test.sh $<TARGET_FILE:sparsepose_tool>
             ${PROJECT_SOURCE_DIR}/tests/data ${CMAKE_CURRENT_BINARY_DIR}/view_browser)
    set_tests_properties(tool_view_browser PROPERTIES LABELS unit SKIP_RETURN_CODE 77 TIMEOUT 300)
  endif()
  add_test(NAME tool_view_skeleton_mismatch COMMAND sparsepose_tool view --pred ${PROJECT_SOURCE_DIR}/tests/data/viewer/predictions.npz
           --truth ${PROJECT_SOURCE_DIR}/tests/data/bvh/cmu_01_01_first120.bvh --out ${CMAKE_CURRENT_BINARY_DIR}/view_unused.html)
  set_tests_properties(tool_view_skeleton_mismatch PROPERTIES LABELS unit PASS_REGULAR_EXPRESSION "has 22 joints, truth .* has 31 joints")
  add_test(NAME tool_view_no_truth COMMAND sparsepose_tool view --pred ${PROJECT_SOURCE_DIR}/tests/data/viewer/predictions.npz
           --out ${CMAKE_CURRENT_BINARY_DIR}/view_unused.html)
  set_tests_properties(tool_view_no_truth PROPERTIES LABELS unit PASS_REGULAR_EXPRESSION "missing required option --truth")
  # sparsepose track: the bundled OpenXR CSV to BVH and JSON lines (tiny random model), and bad inputs.
  add_test(NAME tool_track_csv_bvh COMMAND sparsepose_tool track --model ${PROJECT_SOURCE_DIR}/data/models/tiny_tracker.safetensors
           --input ${PROJECT_SOURCE_DIR}/tests/data/track/cmu_01_01_openxr.csv --frame openxr --out ${CMAKE_CURRENT_BINARY_DIR}/track_csv.bvh)
  set_tests_properties(tool_track_csv_bvh PROPERTIES LABELS unit PASS_REGULAR_EXPRESSION "-> 60 frames at 30 fps")
  add_test(NAME tool_track_npz_jsonl COMMAND sparsepose_tool track --model ${PROJECT_SOURCE_DIR}/data/models/tiny_tracker.safetensors
           --input ${PROJECT_SOURCE_DIR}/data/amass_smplh/smplminitask__ACCAD_A1_Stand.npz --out ${CMAKE_CURRENT_BINARY_DIR}/track_npz.jsonl)
  set_tests_properties(tool_track_npz_jsonl PROPERTIES LABELS unit PASS_REGULAR_EXPRESSION "frame amass, offsets none")
  add_test(NAME tool_track_bad_column COMMAND sparsepose_tool track --model ${PROJECT_SOURCE_DIR}/data/models/tiny_tracker.safetensors
           --input ${PROJECT_SOURCE_DIR}/tests/data/track/bad_column.csv --frame openxr --out ${CMAKE_CURRENT_BINARY_DIR}/track_x.bvh)
  set_tests_properties(tool_track_bad_column PROPERTIES LABELS unit
                       PASS_REGULAR_EXPRESSION "bad_column.csv:1: column 8: unknown column name 'head_qwx'")
  add_test(NAME tool_track_bad_number COMMAND sparsepose_tool track --model ${PROJECT_SOURCE_DIR}/data/models/tiny_tracker.safetensors
           --input ${PROJECT_SOURCE_DIR}/tests/data/track/bad_number.csv --frame openxr --out ${CMAKE_CURRENT_BINARY_DIR}/track_x.bvh)
  set_tests_properties(tool_track_bad_number PROPERTIES LABELS unit
                       PASS_REGULAR_EXPRESSION "bad_number.csv:3: column 4 \\(head_pz\\): '0.1.2' is not a number")
  add_test(NAME tool_track_no_frame COMMAND sparsepose_tool track --model ${PROJECT_SOURCE_DIR}/data/models/tiny_tracker.safetensors
           --input ${PROJECT_SOURCE_DIR}/tests/data/track/cmu_01_01_openxr.csv --out ${CMAKE_CURRENT_BINARY_DIR}/track_x.bvh)
  set_tests_properties(tool_track_no_frame PROPERTIES LABELS unit PASS_REGULAR_EXPRESSION "missing required option --frame")
  add_test(NAME tool_track_no_model COMMAND sparsepose_tool track --model no_such_model.safetensors
           --input ${PROJECT_SOURCE_DIR}/tests/data/track/cmu_01_01_openxr.csv --frame openxr --out ${CMAKE_CURRENT_BINARY_DIR}/track_x.bvh)
  set_tests_properties(tool_track_no_model PROPERTIES LABELS unit WILL_FAIL TRUE)
endif()
