// libFuzzer target: .vdb sculpt sidecars (implicit::read_vdb).
#include "fuzz_input.h"
#include "implicit/sculpt.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace leman;
  const std::string path = fuzz::scratch_path(".vdb");
  fuzz::write_scratch(path, data, size);
  fuzz::expect_clean([&] { implicit::read_vdb(path); });
  return 0;
}
