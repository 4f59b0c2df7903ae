#include "document/json_node.h"

#include "core/files.h"
#include "core/memory.h"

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

// One linear pass before the parser: bytes that are not UTF-8, nesting past the limit (the byte
// of the first bracket too deep), and what the document will take in memory, estimated from its
// tokens (libstdc++ on 64 bits: 16 bytes a value, twice that in a growing array; a heap map per
// object, a tree node with its key per member, a heap vector per array, a heap string per string
// with its characters, each with the allocator's own overhead).
struct Scan {
  size_t bad_utf8 = std::string::npos, too_deep = std::string::npos;
  double bytes = 0;
};

Scan scan(const std::string& t, int max_depth) {
  Scan s;
  int depth = 0;
  double values = 1, objects = 0, members = 0, arrays = 0, strings = 0, chars = 0;
  for (size_t i = 0; i < t.size();) {
    const char c = t[i];
    if (c == '"') {
      ++strings;
      size_t j = i + 1;
      while (j < t.size() && t[j] != '"') {
        if (t[j] == '\\') ++j;
        else if (static_cast<unsigned char>(t[j]) >= 0x80) {
          const size_t n = utf8_sequence(t, j);
          if (n == 0) {
            s.bad_utf8 = j;
            return s;
          }
          j += n - 1;
        }
        ++j;
      }
      chars += double(j - i);
      i = j + 1;
      continue;
    }
    if (static_cast<unsigned char>(c) >= 0x80 && utf8_sequence(t, i) == 0) {
      s.bad_utf8 = i;
      return s;
    }
    if (c == '[' || c == '{') {
      if (++depth > max_depth) {
        s.too_deep = i;
        return s;
      }
      (c == '[' ? arrays : objects) += 1;
      values += 1;
    } else if (c == ']' || c == '}') {
      --depth;
    } else if (c == ',') {
      values += 1;
    } else if (c == ':') {
      members += 1;
    }
    ++i;
  }
  s.bytes = values * 32 + objects * 64 + members * 96 + arrays * 40 + strings * 48 + chars;
  return s;
}

// The parser's message without its "[json.exception.parse_error.101] " tag and cut so the input
// it quotes ("last read: '...'") stays short.
std::string parser_message(const std::string& what) {
  const auto pos = what.find("] ");
  return excerpt(pos == std::string::npos ? what : what.substr(pos + 2), 2 * kExcerptBytes);
}

}  // namespace

json parse_json(const std::string& text, const std::string& name, const JsonOptions& o) {
  const std::string malformed = "malformed " + o.what;
  // "<name>:<line>:<col>: malformed JSON (why)", or for one line "<name>: malformed JSON (column
  // C: why)".
  auto fail_at = [&](size_t byte, const std::string& why) {
    if (o.one_line) throw Error(name + ": " + malformed + " (column " + std::to_string(byte + 1) + ": " + why + ")");
    throw Error(name + ":" + line_col(text, byte) + ": " + malformed + " (" + why + ")");
  };
  check(text.size() <= o.max_bytes, name + ": " + format_bytes(double(text.size())) + " of " + o.what +
                                        " is more than the " + format_bytes(double(o.max_bytes)) +
                                        " LEMAN reads; refusing it");
  const Scan s = scan(text, o.max_depth);
  if (s.bad_utf8 != std::string::npos)
    fail_at(s.bad_utf8, "invalid UTF-8 at byte " + std::to_string(s.bad_utf8));
  if (s.too_deep != std::string::npos)
    fail_at(s.too_deep, "nested more than " + std::to_string(o.max_depth) +
                            " levels deep; LEMAN reads at most " + std::to_string(o.max_depth) +
                            " levels of arrays and objects");
  check_memory(s.bytes, name + ": its " + o.what + " document", "use a smaller file", 0.25);
  try {
    return json::parse(text);
  } catch (const json::parse_error& e) {
    const size_t byte = e.byte > 0 ? e.byte - 1 : 0;
    if (o.one_line) throw Error(name + ": " + malformed + " (" + parser_message(e.what()) + ")");
    throw Error(name + ":" + line_col(text, byte) + ": " + malformed + " (" + parser_message(e.what()) + ")");
  } catch (const json::exception& e) {  // out_of_range: a number too large for a double
    throw Error(name + ": " + malformed + " (" + parser_message(e.what()) + ")");
  }
}

json read_json_file(const std::string& path, const JsonOptions& options) {
  return parse_json(read_file(path, options.max_bytes), path, options);
}

namespace {

void put_excerpt(const json& v, std::string& out, size_t max, int depth) {
  if (out.size() > max) return;
  if (depth > 2 * kMaxJsonDepth) {  // a document built in memory, not read: still bounded
    out += "...";
    return;
  }
  auto quote = [&](const std::string& s) { out += "\"" + excerpt(s, max) + "\""; };
  switch (v.type()) {
    case json::value_t::object: {
      out += '{';
      bool first = true;
      for (auto it = v.begin(); it != v.end() && out.size() <= max; ++it) {
        if (!first) out += ", ";
        first = false;
        quote(it.key());
        out += ": ";
        put_excerpt(*it, out, max, depth + 1);
      }
      out += '}';
      break;
    }
    case json::value_t::array: {
      out += '[';
      for (size_t i = 0; i < v.size() && out.size() <= max; ++i) {
        if (i) out += ", ";
        put_excerpt(v[i], out, max, depth + 1);
      }
      out += ']';
      break;
    }
    case json::value_t::string:
      quote(v.get_ref<const std::string&>());
      break;
    case json::value_t::binary:
      out += "<binary>";
      break;
    default:
      out += v.dump();  // a number, a boolean or null: short
  }
}

}  // namespace

std::string json_excerpt(const json& value, size_t max_bytes) {
  std::string out;
  put_excerpt(value, out, max_bytes, 0);
  if (out.size() <= max_bytes + 3) return out;
  size_t cut = max_bytes;  // at a character boundary: the excerpt is valid UTF-8
  while (cut > 0 && (static_cast<unsigned char>(out[cut]) & 0xC0) == 0x80) --cut;
  return out.substr(0, cut) + "...";
}

std::string dump_json(const json& value, int indent) {
  return value.dump(indent, ' ', false, json::error_handler_t::replace);
}

}  // namespace leman::model
