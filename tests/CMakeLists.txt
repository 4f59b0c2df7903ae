find_package(GTest REQUIRED)
find_package(benchmark REQUIRED)
include(GoogleTest)

# One test binary per module, files mirrored under tests/<module>/.
# LOCK names a resource the binary's tests take in turn (CTest's RESOURCE_LOCK).
function(leman_test name)
  cmake_parse_arguments(T "" "LOCK" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE LEMAN_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    LEMAN_BINARY="$<TARGET_FILE:leman>" LEMAN_NODE_PATH="${CMAKE_BINARY_DIR}/node/node_modules")
  if(T_LOCK)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 RESOURCE_LOCK ${T_LOCK})
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
  endif()
endfunction()

leman_test(test_core SOURCES core/test_files.cpp core/test_numbers.cpp LIBS leman_core)
leman_test(test_implicit SOURCES implicit/test_superquadric.cpp implicit/test_blobby.cpp
  implicit/test_level_set.cpp implicit/test_sculpt.cpp implicit/test_vdb_files.cpp
  LIBS leman_implicit OpenVDB::openvdb)
leman_test(test_mesh SOURCES mesh/test_tri_mesh.cpp mesh/test_obj_io.cpp mesh/test_remesh.cpp
  mesh/test_picker.cpp mesh/test_ply_io.cpp mesh/test_closest.cpp mesh/test_self_intersections.cpp
  mesh/test_alpha_wrap.cpp mesh/test_untangle.cpp LIBS leman_mesh)
leman_test(test_rig SOURCES rig/test_skeleton.cpp rig/test_animation.cpp LIBS leman_document)
leman_test(test_sim SOURCES sim/test_skin_sim.cpp sim/test_self_collision.cpp sim/alloc_count.cpp
  LIBS leman_document TBB::tbb)
leman_test(test_document SOURCES document/test_json_node.cpp document/test_scene_io.cpp document/test_commands.cpp
  document/test_bake.cpp document/test_refine.cpp document/test_skin_checks.cpp document/test_rig_build.cpp
  LIBS leman_document nlohmann_json::nlohmann_json TBB::tbb)
leman_test(test_formats SOURCES formats/test_bvh.cpp formats/test_gltf.cpp formats/test_import_model.cpp
  LIBS leman_formats nlohmann_json::nlohmann_json)
leman_test(test_ui SOURCES ui/test_render.cpp ui/test_gizmo.cpp LIBS leman_ui)
leman_test(test_app SOURCES app/test_cli.cpp app/test_hostile.cpp app/test_sculpt_cli.cpp app/viewer/test_viewer.cpp
  LIBS leman_core leman_document nlohmann_json::nlohmann_json stb OpenVDB::openvdb)
add_dependencies(test_app leman)
# The batch tests share one Slurm cluster (and the two cores): one at a time.
leman_test(test_batch SOURCES app/test_batch.cpp LIBS leman_core nlohmann_json::nlohmann_json LOCK leman_batch)
add_dependencies(test_batch leman)
# `cmake --install` and `cpack -G DEB` of this build folder (they package what is built; one at
# a time, as both run its install script).
leman_test(test_package SOURCES app/test_package.cpp LIBS leman_core nlohmann_json::nlohmann_json
  LOCK leman_install)
target_compile_definitions(test_package PRIVATE LEMAN_BUILD_DIR="${CMAKE_BINARY_DIR}"
  LEMAN_VERSION="${PROJECT_VERSION}")
add_dependencies(test_package leman)
leman_test(test_viewer SOURCES app/viewer/test_listen.cpp LIBS leman_viewer nlohmann_json::nlohmann_json)

# Benchmarks live apart from the tests and never fail a build on time.
add_executable(leman_benchmarks bench/bench_main.cpp)
target_link_libraries(leman_benchmarks PRIVATE leman_document leman_mesh benchmark::benchmark TBB::tbb)
target_compile_definitions(leman_benchmarks PRIVATE LEMAN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
