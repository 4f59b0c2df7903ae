// The one JSON reader: limits on depth, size and memory, UTF-8 checked, short quotes.
#include "document/json_node.h"

#include <gtest/gtest.h>

#include <functional>

#include "core/error.h"

using namespace leman;
using namespace leman::model;

namespace {

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(JsonNode, ParsesWhatIsWithinItsLimits) {
  const json j = parse_json(R"({"a": [1, 2.5, "x", null, true], "b": {"c": {}}})", "t.json");
  EXPECT_EQ(j["a"][1], 2.5);
  EXPECT_EQ(j["a"][2], "x");
  std::string ok(kMaxJsonDepth, '[');
  ok += std::string(kMaxJsonDepth, ']');
  EXPECT_NO_THROW(parse_json(ok, "deep.json"));
}

// 100 000 levels used to overflow the stack (parsing, quoting the value, destroying it): now the
// text is refused at the first bracket too deep, with its place, before anything is built.
TEST(JsonNode, NestingPastTheDepthLimitIsRefusedWithItsPlace) {
  const std::string deep = "{\"a\":\n" + std::string(100000, '[') + std::string(100000, ']') + "}";
  const std::string e = error_of([&] { parse_json(deep, "deep.json"); });
  EXPECT_NE(e.find("deep.json:2:64: malformed JSON (nested more than 64 levels deep"), std::string::npos) << e;
  JsonOptions line;
  line.one_line = true;
  line.what = "JSON command";
  const std::string c = error_of([&] { parse_json(std::string(70, '{'), "script.txt:3", line); });
  EXPECT_NE(c.find("script.txt:3: malformed JSON command (column 65: nested more than 64"), std::string::npos) << c;
}

TEST(JsonNode, BytesThatAreNotUtf8AreRefusedWithTheirOffset) {
  const std::string e = error_of([&] { parse_json("{\"name\": \"ab\xff\"}", "bad.json"); });
  EXPECT_NE(e.find("bad.json:1:13: malformed JSON (invalid UTF-8 at byte 12)"), std::string::npos) << e;
  EXPECT_NE(error_of([&] { parse_json("[1, \xc0\x80]", "bad.json"); }).find("invalid UTF-8 at byte 4"), std::string::npos);
  EXPECT_NE(error_of([&] { parse_json("\"\xed\xa0\x80\"", "bad.json"); }).find("invalid UTF-8"), std::string::npos);
  EXPECT_EQ(parse_json("\"caf\xc3\xa9\"", "ok.json"), "caf\xc3\xa9");
}

TEST(JsonNode, TextPastTheSizeLimitOrTheBudgetIsRefusedBeforeItIsBuilt) {
  JsonOptions small;
  small.max_bytes = 1000;
  EXPECT_NE(error_of([&] { parse_json(std::string(2000, ' ') + "1", "big.json", small); }).find("more than the"),
            std::string::npos);
  // A million empty objects: 3 MB of text, some 170 MB as a document; a budget of 64 MB refuses
  // it before one is made.
  std::string many = "[";
  for (int i = 0; i < 1000000; ++i) many += i ? ",{}" : "{}";
  many += "]";
  ::setenv("LEMAN_MEMORY_LIMIT", "64M", 1);
  const std::string e = error_of([&] { parse_json(many, "many.json"); });
  ::unsetenv("LEMAN_MEMORY_LIMIT");
  EXPECT_NE(e.find("many.json: its JSON document would need"), std::string::npos) << e;
  EXPECT_NE(e.find("more than the memory budget"), std::string::npos) << e;
}

TEST(JsonNode, SyntaxErrorsQuoteTheirInputBriefly) {
  const std::string e = error_of([&] { parse_json("[\"" + std::string(10'000'000, 'z'), "long.json"); });
  EXPECT_NE(e.find("long.json:1:"), std::string::npos);
  EXPECT_NE(e.find("malformed JSON"), std::string::npos);
  EXPECT_LT(e.size(), 400u) << e.substr(0, 400);
  EXPECT_NE(error_of([&] { parse_json("[1e999]", "n.json"); }).find("n.json: malformed JSON"), std::string::npos);
}

TEST(JsonNode, ExcerptsAndDumpsAreBoundedAndNeverThrow) {
  json big = json::array();
  for (int i = 0; i < 100000; ++i) big.push_back(std::string(100, 'v'));
  EXPECT_LT(json_excerpt(big).size(), 100u);
  EXPECT_EQ(json_excerpt(json{{"a", 1}}), "{\"a\": 1}");
  const json bad = std::string("ab\xff");
  EXPECT_EQ(dump_json(bad), "\"ab\xef\xbf\xbd\"");  // the bad byte replaced by U+FFFD
  EXPECT_THROW(bad.dump(), json::exception);        // what the plain dump does
  // A Node's error quotes an excerpt of the value and of a 10 MB key.
  const json doc = parse_json("{\"" + std::string(10'000'000, 'k') + "\": 1}", "k.json");
  const std::string e = error_of([&] { Node(doc, "", "k.json").object({"name"}); });
  EXPECT_LT(e.size(), 400u);
  EXPECT_NE(e.find("unknown key"), std::string::npos);
}
