// PNG encoding through stb_image_write (implementation compiled into Debian's libstb).
#include "ui/png.h"

#include <stb/stb_image_write.h>

#include "core/error.h"
#include "core/files.h"

namespace leman::ui {
namespace {

void append_to_string(void* context, void* data, int size) {
  static_cast<std::string*>(context)->append(static_cast<const char*>(data), size_t(size));
}

}  // namespace

void write_png(const std::string& path, int width, int height,
               const std::vector<unsigned char>& rgba) {
  check(width > 0 && height > 0,
        path + ": cannot write a PNG of " + std::to_string(width) + "x" + std::to_string(height));
  const size_t row = size_t(width) * 4;
  check(rgba.size() == row * size_t(height),
        path + ": expected " + std::to_string(row * size_t(height)) + " RGBA bytes for " +
            std::to_string(width) + "x" + std::to_string(height) + ", got " +
            std::to_string(rgba.size()));
  // A negative stride walks the bottom-up read-back from its last row: the file is top-down.
  const unsigned char* last_row = rgba.data() + row * size_t(height - 1);
  std::string encoded;
  const int ok =
      stbi_write_png_to_func(append_to_string, &encoded, width, height, 4, last_row, -int(row));
  check(ok != 0 && !encoded.empty(), path + ": PNG encoding failed");
  write_file_atomic(path, encoded);
}

}  // namespace leman::ui
