# libFuzzer targets, one per parser (configure with clang and -DLEMAN_FUZZ=ON; setup.sh's test
# mode does, in its sanitizer build). Each target is two CTest tests:
#   fuzz_<x>_regressions  runs every saved input of corpus/<x>/ and regressions/<x>/ once;
#   fuzz_<x>              fuzzes for LEMAN_FUZZ_SECONDS from those seeds, with the dictionary
#                         dict/<dict>.dict, inputs up to 64 KB (room for nesting thousands deep),
#                         and fails on any crash, hang (> 10 s per input), leak, sanitizer report
#                         or single allocation over 1 GB (LEMAN's budgets are set to 512 MiB, so
#                         anything that big escaped a check). A crashing input is written to
#                         ${CMAKE_BINARY_DIR}/fuzz-artifacts/; keep it in regressions/<x>/.
set(LEMAN_FUZZ_SECONDS 30 CACHE STRING "Seconds each fuzz target runs in the test suite")
file(MAKE_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz-artifacts)

function(leman_fuzz name)
  cmake_parse_arguments(F "" "DICT" "LIBS" ${ARGN})
  add_executable(fuzz_${name} fuzz_${name}.cpp)
  target_link_libraries(fuzz_${name} PRIVATE ${F_LIBS})
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  target_compile_definitions(fuzz_${name} PRIVATE LEMAN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  set(seeds ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  set(regressions ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
  file(GLOB saved ${seeds}/* ${regressions}/*)
  add_test(NAME fuzz_${name}_regressions COMMAND fuzz_${name} -rss_limit_mb=3072 -malloc_limit_mb=1024 ${saved})
  set(work ${CMAKE_BINARY_DIR}/fuzz-corpus/${name})
  file(MAKE_DIRECTORY ${work})
  set(dirs ${work})
  if(EXISTS ${seeds})
    list(APPEND dirs ${seeds})
  endif()
  if(EXISTS ${regressions})
    list(APPEND dirs ${regressions})
  endif()
  add_test(NAME fuzz_${name}
    COMMAND fuzz_${name} -max_total_time=${LEMAN_FUZZ_SECONDS} -timeout=10 -rss_limit_mb=3072
            -malloc_limit_mb=1024 -max_len=65536 -dict=${CMAKE_CURRENT_SOURCE_DIR}/dict/${F_DICT}.dict
            -print_final_stats=1 -artifact_prefix=${CMAKE_BINARY_DIR}/fuzz-artifacts/${name}- ${dirs})
  set_tests_properties(fuzz_${name} fuzz_${name}_regressions PROPERTIES TIMEOUT 600 ENVIRONMENT LEMAN_MEMORY_LIMIT=512M)
endfunction()

leman_fuzz(json DICT json LIBS leman_document)
leman_fuzz(scene DICT scene LIBS leman_document)
leman_fuzz(commands DICT commands LIBS leman_document)
leman_fuzz(obj DICT obj LIBS leman_mesh)
leman_fuzz(ply DICT ply LIBS leman_document leman_mesh)
leman_fuzz(bvh DICT bvh LIBS leman_formats)
leman_fuzz(model DICT model LIBS leman_formats)
leman_fuzz(vdb DICT vdb LIBS leman_document OpenVDB::openvdb)
leman_fuzz(events DICT events LIBS leman_viewer)
