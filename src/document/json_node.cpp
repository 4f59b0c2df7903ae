#include "document/json_node.h"

namespace leman::model {
namespace {

std::string line_col(const std::string& text, size_t byte) {
  size_t line = 1, col = 1;
  for (size_t i = 0; i < byte && i < text.size(); ++i) {
    if (text[i] == '\n') {
      ++line;
      col = 1;
    } else {
      ++col;
    }
  }
  return std::to_string(line) + ":" + std::to_string(col);
}

}  // namespace

json parse_json(const std::string& text, const std::string& name) {
  try {
    return json::parse(text);
  } catch (const json::parse_error& e) {
    std::string what = e.what();
    const auto pos = what.find("parse error");
    if (pos != std::string::npos) what = what.substr(pos);
    throw Error(name + ":" + line_col(text, e.byte > 0 ? e.byte - 1 : 0) + ": malformed JSON (" +
                what + ")");
  } catch (const json::exception& e) {  // out_of_range: a number too large for a double
    throw Error(name + ": malformed JSON (" + std::string(e.what()) + ")");
  }
}

}  // namespace leman::model
