cmake_minimum_required(VERSION 3.18)
project(leman VERSION 0.1.0 LANGUAGES CXX)

# LEMAN - Layered Elastic Model ANimation. GPL-3.0-or-later.
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
option(LEMAN_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(LEMAN_TESTS "Build the tests and benchmarks" ON)
option(LEMAN_FUZZ "Build the libFuzzer targets of tests/fuzz (clang only)" OFF)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

add_compile_options(-Wall -Wextra)
if(LEMAN_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
  if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    add_compile_options(-fsanitize-ignorelist=${CMAKE_CURRENT_SOURCE_DIR}/tests/sanitizer/ubsan.ignorelist)
  endif()
endif()
if(LEMAN_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "LEMAN_FUZZ needs clang (CXX=clang++-14): libFuzzer is clang's")
  endif()
  # Coverage for the fuzzers in the parsers (the rest of the code runs uninstrumented, so the
  # sanitizer run of the whole suite stays fast); only the fuzz targets link libFuzzer's main.
  set_source_files_properties(
    src/core/files.cpp src/model/scene_io.cpp src/model/commands.cpp src/model/bvh.cpp
    src/model/skin_layers.cpp mesh/obj_io.cpp mesh/ply_io.cpp implicit/sculpt.cpp src/app/events.cpp
    PROPERTIES COMPILE_OPTIONS -fsanitize=fuzzer-no-link)
endif()

# --- third-party libraries (Debian 12 packages) ---
find_path(OPENVDB_FIND_MODULE_DIR FindOpenVDB.cmake
  PATHS /usr/lib/${CMAKE_LIBRARY_ARCHITECTURE}/cmake/OpenVDB NO_DEFAULT_PATH REQUIRED)
list(APPEND CMAKE_MODULE_PATH ${OPENVDB_FIND_MODULE_DIR})
find_package(OpenVDB 10 REQUIRED)
find_package(TBB REQUIRED)
find_package(CGAL 5.5 REQUIRED)
find_package(embree 3.13 REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3 REQUIRED)
find_package(glfw3 3.3 REQUIRED)
find_package(assimp 5 REQUIRED)
set(OpenGL_GL_PREFERENCE GLVND)
find_package(OpenGL REQUIRED COMPONENTS OpenGL EGL)
find_package(PkgConfig REQUIRED)
pkg_check_modules(IMGUI REQUIRED IMPORTED_TARGET imgui)

# --- modules: target_link_libraries is the dependency diagram ---
add_library(leman_core STATIC
  src/core/files.cpp)
target_include_directories(leman_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(leman_core PUBLIC Eigen3::Eigen)

# OpenVDB lives only here; its headers stay out of implicit's public headers.
add_library(leman_implicit STATIC
  implicit/superquadric.cpp
  implicit/blobby.cpp
  implicit/level_set.cpp
  implicit/block_table.cpp
  implicit/union_query.cpp
  implicit/brush.cpp
  implicit/dab_kernels.cpp
  implicit/sculpt_session.cpp
  implicit/chunk_mesh.cpp
  implicit/sculpt.cpp)
target_link_libraries(leman_implicit PUBLIC leman_core PRIVATE OpenVDB::openvdb TBB::tbb)

# CGAL and Embree live only here.
add_library(leman_mesh STATIC
  mesh/tri_mesh.cpp
  mesh/obj_io.cpp
  mesh/remesh.cpp
  mesh/closest.cpp
  mesh/ply_io.cpp
  mesh/picker.cpp)
target_link_libraries(leman_mesh PUBLIC leman_core PRIVATE CGAL::CGAL embree)

add_library(leman_model STATIC
  src/model/skeleton.cpp
  src/model/animation.cpp
  src/model/scene.cpp
  src/model/scene_io.cpp
  src/model/rig.cpp
  src/model/sparse_solve.cpp
  src/model/skin_sim.cpp
  src/model/bake.cpp
  src/model/commands.cpp
  src/model/bvh.cpp
  src/model/skin_layers.cpp
  src/model/refine.cpp
  src/model/gltf.cpp
  src/model/ik.cpp
  src/model/import_model.cpp)
# METIS: nested-dissection ordering for the skin's sparse factorisation (less fill, and two
# halves of the elimination tree that the solve sweeps on two threads).
find_path(METIS_INCLUDE_DIR metis.h REQUIRED)
find_library(METIS_LIBRARY metis REQUIRED)
target_include_directories(leman_model PRIVATE ${METIS_INCLUDE_DIR})
target_link_libraries(leman_model PUBLIC leman_core leman_implicit leman_mesh
  PRIVATE nlohmann_json::nlohmann_json TBB::tbb assimp::assimp ${METIS_LIBRARY})

# GL, EGL, GLFW and Dear ImGui live only here.
add_library(leman_ui STATIC
  ui/camera.cpp
  ui/gizmo.cpp
  ui/renderer.cpp
  ui/offscreen.cpp
  ui/png.cpp
  ui/window.cpp)
target_link_libraries(leman_ui PUBLIC leman_core PRIVATE OpenGL::OpenGL OpenGL::EGL stb glfw PkgConfig::IMGUI)

# Event files of the modeler (scripts, recordings); no GL, so they can be fuzzed alone.
add_library(leman_events STATIC
  src/app/events.cpp)
target_link_libraries(leman_events PUBLIC leman_core PRIVATE nlohmann_json::nlohmann_json)

add_executable(leman
  src/app/main.cpp
  src/app/cli.cpp
  src/app/bench.cpp
  src/app/render_scene.cpp
  src/app/viewer.cpp
  src/app/listen.cpp
  src/app/plot.cpp
  src/app/soak.cpp)
target_link_libraries(leman PRIVATE leman_model leman_ui leman_events nlohmann_json::nlohmann_json TBB::tbb PkgConfig::IMGUI stb)
target_compile_definitions(leman PRIVATE LEMAN_DATA_DIR="${PROJECT_SOURCE_DIR}/data")

if(LEMAN_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(LEMAN_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
