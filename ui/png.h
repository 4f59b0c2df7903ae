// PNG output for renders: encodes an RGBA8 framebuffer read-back and writes it atomically.
#pragma once
#include <string>
#include <vector>

namespace leman::ui {

/// Writes `rgba` (width*height*4 bytes, rows bottom-to-top as glReadPixels returns them) to `path`
/// as a top-down RGBA PNG, atomically. Throws Error naming the path if the size is wrong or the
/// file cannot be encoded or written.
void write_png(const std::string& path, int width, int height,
               const std::vector<unsigned char>& rgba);

}  // namespace leman::ui
