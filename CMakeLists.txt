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
    src/core/files.cpp src/core/error.cpp src/core/numbers.cpp src/document/json_node.cpp src/document/scene_io.cpp src/document/commands.cpp src/formats/bvh.cpp
    src/formats/model_file.cpp src/formats/model_rig.cpp
    src/document/skin_layers.cpp mesh/obj_io.cpp mesh/ply_io.cpp implicit/sculpt.cpp src/app/viewer/events.cpp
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
  src/core/error.cpp
  src/core/files.cpp
  src/core/memory.cpp
  src/core/numbers.cpp)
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
  mesh/cgal_surface.cpp
  mesh/closest.cpp
  mesh/ply_io.cpp
  mesh/picker.cpp
  mesh/untangle.cpp)
target_link_libraries(leman_mesh PUBLIC leman_core PRIVATE CGAL::CGAL embree)

# The kinematic rig: skeleton, key postures, inverse kinematics, and the muscles and skin rest
# state a skeleton carries at any posture.
add_library(leman_rig STATIC
  src/rig/skeleton.cpp
  src/rig/animation.cpp
  src/rig/ik.cpp
  src/rig/rig.cpp)
target_link_libraries(leman_rig PUBLIC leman_core leman_implicit leman_mesh)

# The skin simulation: the projective-dynamics step, its contact passes and the sparse solve.
# METIS: nested-dissection ordering for the factorisation (less fill, and two halves of the
# elimination tree that the solve sweeps on two threads).
add_library(leman_sim STATIC
  src/sim/skin_sim.cpp
  src/sim/contact.cpp
  src/sim/proximity.cpp
  src/sim/self_collision.cpp
  src/sim/sparse_solve.cpp)
find_path(METIS_INCLUDE_DIR metis.h REQUIRED)
find_library(METIS_LIBRARY metis REQUIRED)
target_include_directories(leman_sim PRIVATE ${METIS_INCLUDE_DIR})
target_link_libraries(leman_sim PUBLIC leman_rig PRIVATE TBB::tbb ${METIS_LIBRARY})

# The document: the scene and its file, commands and undo, skin layers, building the rig from
# the scene, refine, bake and resume.
add_library(leman_document STATIC
  src/document/scene.cpp
  src/document/json_node.cpp
  src/document/scene_io.cpp
  src/document/skin_layers.cpp
  src/document/rig_build.cpp
  src/document/commands.cpp
  src/document/refine.cpp
  src/document/skin_checks.cpp
  src/document/bake.cpp)
# nlohmann_json is public: document/json_node.h, the reader every JSON input goes through, hands
# out its documents.
target_link_libraries(leman_document PUBLIC leman_rig leman_sim nlohmann_json::nlohmann_json
  PRIVATE TBB::tbb)

# Files of other tools: BVH motion capture, glTF and point caches out, assimp import (assimp
# lives only here).
add_library(leman_formats STATIC
  src/formats/bvh.cpp
  src/formats/dof_fit.cpp
  src/formats/gltf.cpp
  src/formats/model_file.cpp
  src/formats/model_rig.cpp
  src/formats/model_skin.cpp
  src/formats/auto_muscles.cpp
  src/formats/sandbox.cpp
  src/formats/assimp_read.cpp
  src/formats/import_model.cpp)
target_link_libraries(leman_formats PUBLIC leman_document PRIVATE nlohmann_json::nlohmann_json assimp::assimp)

# GL, EGL, GLFW and Dear ImGui live only here.
add_library(leman_ui STATIC
  ui/camera.cpp
  ui/gizmo.cpp
  ui/renderer.cpp
  ui/offscreen.cpp
  ui/png.cpp
  ui/window.cpp)
target_link_libraries(leman_ui PUBLIC leman_core PRIVATE OpenGL::OpenGL OpenGL::EGL stb glfw PkgConfig::IMGUI)

# The modeler (`leman view`): session, simulation worker, event player, socket, tools, panels.
# Its tools are every tools/*_tool.cpp (a new tool is its file plus one line of tool_list.inc).
file(GLOB VIEWER_TOOLS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/app/viewer/tools/*_tool.cpp)
list(SORT VIEWER_TOOLS)
add_library(leman_viewer STATIC
  src/app/viewer/viewer.cpp
  src/app/viewer/session.cpp
  src/app/viewer/stage.cpp
  src/app/viewer/sim_worker.cpp
  src/app/viewer/context.cpp
  src/app/viewer/actions.cpp
  src/app/viewer/gizmos.cpp
  src/app/viewer/input.cpp
  src/app/viewer/scene_draw.cpp
  src/app/viewer/events.cpp
  src/app/viewer/event_player.cpp
  src/app/viewer/listen.cpp
  src/app/viewer/socket.cpp
  src/app/viewer/tools/tools.cpp
  ${VIEWER_TOOLS}
  src/app/viewer/panels/panels.cpp
  src/app/viewer/panels/main_menu.cpp
  src/app/viewer/panels/outliner.cpp
  src/app/viewer/panels/properties.cpp
  src/app/viewer/panels/joint_properties.cpp
  src/app/viewer/panels/muscle_properties.cpp
  src/app/viewer/panels/skin_properties.cpp
  src/app/viewer/panels/timeline.cpp
  src/app/viewer/panels/simulation_panel.cpp
  src/app/viewer/panels/messages.cpp
  src/app/viewer/panels/popups.cpp)
target_link_libraries(leman_viewer PUBLIC leman_document leman_formats leman_ui
  PRIVATE nlohmann_json::nlohmann_json TBB::tbb PkgConfig::IMGUI)

# The `leman` executable: one file per subcommand group.
add_executable(leman
  src/app/main.cpp
  src/app/cli.cpp
  src/app/args.cpp
  src/app/bake_folder.cpp
  src/app/cmd_info.cpp
  src/app/cmd_bake.cpp
  src/app/cmd_check.cpp
  src/app/cmd_refine.cpp
  src/app/cmd_render.cpp
  src/app/cmd_view.cpp
  src/app/cmd_import.cpp
  src/app/bench.cpp
  src/app/render_scene.cpp
  src/app/plot.cpp
  src/app/soak.cpp
  src/app/cmd_batch.cpp
  src/app/batch/manifest.cpp
  src/app/batch/shot_scene.cpp
  src/app/batch/batch_folder.cpp
  src/app/batch/shot_task.cpp
  src/app/batch/local_run.cpp
  src/app/batch/slurm.cpp
  src/app/batch/status.cpp
  src/app/batch/process.cpp)
target_link_libraries(leman PRIVATE leman_viewer leman_formats leman_document leman_ui
  nlohmann_json::nlohmann_json TBB::tbb stb)
target_compile_definitions(leman PRIVATE LEMAN_DATA_DIR="${PROJECT_SOURCE_DIR}/data" LEMAN_VERSION="${PROJECT_VERSION}")
# `leman plot` draws its labels with stb_easy_font (Debian's libstb-dev).
find_path(STB_INCLUDE_DIR stb_easy_font.h PATH_SUFFIXES stb REQUIRED)
target_include_directories(leman SYSTEM PRIVATE ${STB_INCLUDE_DIR})

# Installed layout: bin/leman, share/leman/{characters,docs,README.md,LICENSE}; the binary finds
# its sample characters through ../share/leman (app/args.h data_dir).
include(GNUInstallDirs)
install(TARGETS leman RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY data/characters DESTINATION ${CMAKE_INSTALL_DATADIR}/leman)
install(DIRECTORY docs DESTINATION ${CMAKE_INSTALL_DATADIR}/leman)
install(FILES README.md LICENSE DESTINATION ${CMAKE_INSTALL_DATADIR}/leman)

# `cpack -G DEB` in the build folder: leman_<version>_<arch>.deb for Debian 12, its dependencies
# found by dpkg-shlibdeps (dpkg-dev) from the libraries the binary links.
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME leman)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_CONTACT "LEMAN developers")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY
  "layered, physically animated characters: skeleton, implicit muscles, elastic skin")
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION graphics)
# Mesa's EGL and GL drivers: `leman render` and `leman view` draw through them.
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "libegl-mesa0, libgl1-mesa-dri")
# CPack installs through cmake_install.cmake under /usr, stripped, as `cmake --install` does,
# instead of building the `preinstall` target first (which builds every test): it packages what
# is built.
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
file(WRITE ${CMAKE_BINARY_DIR}/cpack_install.cmake
  "set(CMAKE_INSTALL_PREFIX \"${CPACK_PACKAGING_INSTALL_PREFIX}\")\n"
  "set(CMAKE_INSTALL_DO_STRIP 1)\n"
  "include(\"${CMAKE_BINARY_DIR}/cmake_install.cmake\")\n")
set(CPACK_INSTALL_CMAKE_PROJECTS "")
set(CPACK_INSTALL_SCRIPTS ${CMAKE_BINARY_DIR}/cpack_install.cmake)
find_program(DPKG_SHLIBDEPS dpkg-shlibdeps)
if(DPKG_SHLIBDEPS)
  set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
else()
  message(STATUS "dpkg-shlibdeps not found (apt-get install dpkg-dev): the .deb names no dependencies")
endif()
include(CPack)

if(LEMAN_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(LEMAN_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
