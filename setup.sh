#!/usr/bin/env bash
# LEMAN set-up on Debian 12: installs the dependencies, builds, then runs the main job or the tests.
#   bash setup.sh demo   install, build, bake and render the default character into out/arm/
#   bash setup.sh test   install, build, run the whole test suite (CTest); then build it again
#                        with clang, AddressSanitizer and UndefinedBehaviorSanitizer (in
#                        build-sanitize/) and run it there too, with every parser's libFuzzer
#                        target fuzzed for LEMAN_FUZZ_SECONDS (default 30) each. As root it
#                        runs a single-node Slurm cluster for the batch tests meanwhile
#                        (state in BUILD_DIR/slurm-cluster/, stopped when the tests end)
#   bash setup.sh build  install and build only
# Options via the environment: BUILD_DIR (default build), SANITIZE_BUILD_DIR (default
# build-sanitize), LEMAN_FUZZ_SECONDS.
set -euo pipefail
cd "$(dirname "$0")"
mode=${1:-demo}
build=${BUILD_DIR:-build}

packages=(cmake g++ make pkgconf ccache
  libopenvdb-dev libboost-iostreams-dev libcgal-dev libembree-dev libeigen3-dev libtbb-dev
  libglfw3-dev libimgui-dev libstb-dev libglew-dev libgl-dev libegl-dev
  libgtest-dev libgmock-dev libbenchmark-dev nlohmann-json3-dev libassimp-dev libmetis-dev
  xvfb xauth libgl1-mesa-dri libegl-mesa0 mesa-utils assimp-testmodels dpkg-dev
  clang-14 libclang-rt-14-dev
  slurmctld slurmd slurm-client munge)

# The Khronos glTF validator (npm), used by the tests to check the .glb export.
gltf_validator_version=2.0.0-dev.3.10

install_deps() {
  local missing=()
  for p in "${packages[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if [ ${#missing[@]} -gt 0 ]; then
    echo "setup: installing ${missing[*]}"
    local sudo=""
    [ "$(id -u)" -eq 0 ] || sudo=sudo
    $sudo apt-get update
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y --no-install-recommends "${missing[@]}"
  fi
  # Node.js and npm for the glTF validator: Debian's packages unless a Node.js with its own npm
  # is already installed (Debian's npm package conflicts with those).
  if ! command -v npm >/dev/null 2>&1 || ! command -v node >/dev/null 2>&1; then
    echo "setup: installing nodejs npm"
    local sudo=""
    [ "$(id -u)" -eq 0 ] || sudo=sudo
    $sudo apt-get update
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y --no-install-recommends nodejs npm
  fi
}

install_validator() {
  local dir=${1:-$build}
  if [ ! -f "$dir/node/node_modules/gltf-validator/package.json" ]; then
    echo "setup: installing gltf-validator $gltf_validator_version (npm)"
    mkdir -p "$dir/node"
    npm install --prefix "$dir/node" --no-audit --no-fund --loglevel=error \
      "gltf-validator@$gltf_validator_version" ||
      echo "setup: warning: npm could not install gltf-validator; the .glb validation test will fail" >&2
  fi
}

build_all() {
  cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release
  cmake --build "$build" -j2
  install_validator "$build"
}

# The whole suite again under ASan + UBSan (clang), the fuzz targets included.
sanitized_tests() {
  local sbuild=${SANITIZE_BUILD_DIR:-build-sanitize}
  CC=clang-14 CXX=clang++-14 cmake -S . -B "$sbuild" -DCMAKE_BUILD_TYPE=Release \
    -DLEMAN_SANITIZE=ON -DLEMAN_FUZZ=ON -DLEMAN_FUZZ_SECONDS="${LEMAN_FUZZ_SECONDS:-30}"
  cmake --build "$sbuild" -j2
  install_validator "$sbuild"
  # intercept_tls_get_addr=0: clang 14's runtime can misread a dynamic TLS block (Mesa's, in the
  # modeler's tests) as an old glibc header, and LeakSanitizer's tracer then dies at exit
  # ("Tracer caught signal 11") with no leak found; fixed in later runtimes.
  ASAN_OPTIONS=detect_leaks=1:check_initialization_order=1:strict_init_order=1:intercept_tls_get_addr=0 \
    LSAN_OPTIONS=suppressions="$PWD/tests/sanitizer/lsan.supp":print_suppressions=0:intercept_tls_get_addr=0 \
    UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    ctest --test-dir "$sbuild" --output-on-failure -j2
}

# The batch tests' Slurm cluster of one node (tests/tools/slurm_cluster.sh): started before the
# tests, stopped after them however they end; the tests find it through LEMAN_SLURM_CONF.
slurm_dir=""
start_slurm() {
  if [ "$(id -u)" -ne 0 ]; then
    echo "setup: warning: not root, so no Slurm cluster: the Slurm batch tests will be skipped" >&2
    return 0
  fi
  mkdir -p "$build"
  slurm_dir="$(cd "$build" && pwd)/slurm-cluster"
  trap stop_slurm EXIT
  bash tests/tools/slurm_cluster.sh start "$slurm_dir" >/dev/null
  export LEMAN_SLURM_CONF="$slurm_dir/slurm.conf"
  echo "setup: Slurm cluster of one node up (SLURM_CONF=$LEMAN_SLURM_CONF)"
}
stop_slurm() {
  [ -n "$slurm_dir" ] || return 0
  bash tests/tools/slurm_cluster.sh stop "$slurm_dir" || true
  slurm_dir=""
}

case "$mode" in
  demo)
    install_deps
    build_all
    mkdir -p out
    "$build/leman" info data/characters/arm.json
    "$build/leman" bake data/characters/arm.json --out out/arm --format obj,glb,pc2
    for t in 0.0 0.9 1.5 2.5; do
      "$build/leman" render data/characters/arm.json --bake out/arm --time "$t" --out "out/arm_t$t.png"
    done
    "$build/leman" bake data/characters/gummy.json --out out/gummy
    for t in 0.4 1.1; do
      "$build/leman" render data/characters/gummy.json --bake out/gummy --time "$t" --out "out/gummy_t$t.png"
    done
    "$build/leman" bake data/characters/cmu_01_01.json --out out/cmu_01_01 --format obj,glb
    for t in 2.0 6.0; do
      "$build/leman" render data/characters/cmu_01_01.json --bake out/cmu_01_01 --time "$t" --skin-alpha 1 \
        --out "out/cmu_01_01_t$t.png"
    done
    echo "setup: baked frames in out/arm/, out/gummy/ and out/cmu_01_01/ (skin_NNNN.obj, bake.json,"
    echo "       skin.glb; out/arm/skin.pc2); pictures out/*.png"
    ;;
  test)
    install_deps
    build_all
    start_slurm
    ctest --test-dir "$build" --output-on-failure -j2
    sanitized_tests
    stop_slurm
    ;;
  build)
    install_deps
    build_all
    ;;
  *)
    echo "usage: bash setup.sh [demo|test|build]" >&2
    exit 2
    ;;
esac
