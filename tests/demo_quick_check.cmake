# ctest demo_quick: runs `sparsepose demo --quick --jobs 2 --out OUT --force` (the default rows, 2 seeds each,
# two runs training at once) from the source directory, then checks that the demo wrote every file it
# promises, that metrics.json has the eval command's keys for every run, that tables.json holds Tables 1
# and 4 with every row's two seeds, and that ours-seed1 trained alone at --jobs 1 has the same metrics.
#   cmake -DTOOL=<sparsepose> -DSRC=<source dir> -DOUT=<output dir> -P demo_quick_check.cmake
execute_process(COMMAND ${TOOL} demo --quick --force --quiet --jobs 2 --out ${OUT} WORKING_DIRECTORY ${SRC}
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
message("${out}")
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "sparsepose demo --quick exited with ${rc}:\n${err}")
endif()
foreach(f demo.json metrics.json tables.json dataset/dataset.json dataset/sequences.bin runs/prior_md/model.safetensors
          runs/ours/seed1/prior/model.safetensors runs/ours/seed1/sparse/model.safetensors
          runs/ours/seed1/sequence/model.safetensors runs/ours/seed2/sequence/model.safetensors
          runs/no_motion_prior/seed2/sequence/model.safetensors runs/avatarposer/seed1/avatarposer/model.safetensors
          runs/vaehmd_pose/seed2/model.safetensors runs/vaehmd/seed2/vaehmd/model.safetensors
          runs/ours/seed1/sequence/log.jsonl runs/ours/seed1/sequence/curves.svg
          predictions/ours-seed1/index.json predictions/no_motion_prior-seed2/index.json
          predictions/avatarposer-seed1/index.json predictions/vaehmd-seed2/index.json predictions/mean-pose/index.json)
  if(NOT EXISTS ${OUT}/${f})
    message(FATAL_ERROR "demo --quick did not write ${OUT}/${f}")
  endif()
endforeach()
file(READ ${OUT}/tables.json t)
foreach(table_rows "table1;4" "table4;2")
  list(GET table_rows 0 table)
  list(GET table_rows 1 expected)
  string(JSON n LENGTH "${t}" ${table} rows)
  if(NOT n EQUAL expected)
    message(FATAL_ERROR "tables.json: ${table} has ${n} rows, expected ${expected}")
  endif()
endforeach()
string(JSON label GET "${t}" table1 rows 1 label)
string(JSON seeds LENGTH "${t}" table1 rows 1 seeds)
string(JSON mean_type TYPE "${t}" table1 rows 1 every_frame mpjpe_cm mean)
if(NOT label STREQUAL "AvatarPoser" OR NOT seeds EQUAL 2 OR NOT mean_type STREQUAL "NUMBER")
  message(FATAL_ERROR "tables.json: Table 1 row 2 is '${label}' with ${seeds} seeds and an MPJPE mean of type ${mean_type}")
endif()
string(JSON label GET "${t}" table4 rows 1 label)
if(NOT label STREQUAL "No Motion Prior")
  message(FATAL_ERROR "tables.json: Table 4 row 2 is '${label}', expected No Motion Prior")
endif()
if(NOT out MATCHES "Table 1, ours against the baselines" OR NOT out MATCHES "Table 4, ablations")
  message(FATAL_ERROR "the demo did not print Tables 1 and 4")
endif()
file(GLOB npz ${OUT}/predictions/mean-pose/*.npz)
list(LENGTH npz n)
if(n LESS 1)
  message(FATAL_ERROR "demo --quick wrote no prediction .npz files")
endif()
file(READ ${OUT}/metrics.json j)
string(JSON models LENGTH "${j}" models)
if(NOT models EQUAL 9)
  message(FATAL_ERROR "metrics.json has ${models} models, expected 9 (4 default rows x 2 seeds, mean-pose)")
endif()
math(EXPR last "${models} - 1")
foreach(i RANGE ${last})
  string(JSON name GET "${j}" models ${i} name)
  string(JSON frames GET "${j}" models ${i} frames)
  if(frames LESS 1)
    message(FATAL_ERROR "metrics.json: model ${name} counts ${frames} frames")
  endif()
  foreach(col metrics full_history)
    foreach(k mpjpe_cm legs_mpjpe_cm global_mpjpe_cm mpjve_cm_s mpjre_deg jitter hand_pe_cm upper_pe_cm lower_pe_cm
              root_pe_cm motion_distance fid foot_sliding_cm)
      string(JSON t ERROR_VARIABLE e TYPE "${j}" models ${i} ${col} ${k})
      if(e)
        message(FATAL_ERROR "metrics.json: model ${name} ${col} lacks ${k}")
      endif()
    endforeach()
    string(JSON t TYPE "${j}" models ${i} ${col} mpjpe_cm)
    if(NOT t STREQUAL "NUMBER")
      message(FATAL_ERROR "metrics.json: model ${name} ${col}.mpjpe_cm is ${t}, expected a number")
    endif()
    string(JSON t TYPE "${j}" models ${i} ${col} motion_distance)
    if(NOT t STREQUAL "NUMBER")
      message(FATAL_ERROR "metrics.json: model ${name} ${col}.motion_distance is ${t} (the second prior should give it)")
    endif()
  endforeach()
endforeach()
message("demo_quick: all files and keys present")

# --jobs: a run's result does not depend on what trained beside it. ours-seed1 (with its prior, sparse
# encoder and the Motion Distance prior) trained one run after the other, alone, must give the same
# metrics.json entry, number for number, as in the --jobs 2 demo above.
execute_process(COMMAND ${TOOL} demo --quick --force --quiet --jobs 1 --rows ours --seeds 1 --out ${OUT}_jobs1
                WORKING_DIRECTORY ${SRC} RESULT_VARIABLE rc OUTPUT_VARIABLE out1 ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "sparsepose demo --quick --jobs 1 --rows ours --seeds 1 exited with ${rc}:\n${err}")
endif()
file(READ ${OUT}_jobs1/metrics.json j1)
string(JSON name0 GET "${j}" models 0 name)
string(JSON name1 GET "${j1}" models 0 name)
string(JSON ours0 GET "${j}" models 0)
string(JSON ours1 GET "${j1}" models 0)
if(NOT name0 STREQUAL "ours-seed1" OR NOT name1 STREQUAL "ours-seed1" OR NOT ours0 STREQUAL ours1)
  message(FATAL_ERROR "ours-seed1 at --jobs 2 (${name0}) and alone at --jobs 1 (${name1}) differ:\n${ours0}\n${ours1}")
endif()
message("demo_quick: ours-seed1 the same at --jobs 1 and 2")

# --resume on the finished demo: nothing is trained again (every run says it is finished, the dataset is
# kept), everything is evaluated again, and the tables are the same bytes. With --force it is refused.
file(READ ${OUT}/tables.json tables_before)
execute_process(COMMAND ${TOOL} demo --quick --resume --quiet --out ${OUT} WORKING_DIRECTORY ${SRC}
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "sparsepose demo --quick --resume exited with ${rc}:\n${out}\n${err}")
endif()
string(REGEX MATCHALL "the run is already finished" finished "${out}")
list(LENGTH finished n_finished)
if(NOT n_finished EQUAL 15 OR NOT out MATCHES "--resume: keeping")
  message(FATAL_ERROR "demo --resume: ${n_finished} runs said they were finished (expected all 15: prior_md and the 14 of the default rows), or the dataset was not kept:\n${out}")
endif()
file(READ ${OUT}/tables.json tables_after)
if(NOT tables_after STREQUAL tables_before)
  message(FATAL_ERROR "demo --resume changed tables.json")
endif()
execute_process(COMMAND ${TOOL} demo --quick --resume --force --quiet --out ${OUT} WORKING_DIRECTORY ${SRC}
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 2 OR NOT err MATCHES "--resume and --force contradict each other")
  message(FATAL_ERROR "demo --resume --force: exit ${rc}, expected 2 with a message; stderr: ${err}")
endif()
execute_process(COMMAND ${TOOL} demo --resume --quiet --out ${OUT} WORKING_DIRECTORY ${SRC}
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 2 OR NOT err MATCHES "has quick true, this run false")
  message(FATAL_ERROR "demo --resume without --quick on a --quick demo: exit ${rc}, expected 2 naming the field; stderr: ${err}")
endif()
message("demo_quick: --resume re-evaluated without training, same tables")
