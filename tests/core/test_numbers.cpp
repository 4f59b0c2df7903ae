#include "core/numbers.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"
#include "core/memory.h"

using namespace leman;

TEST(Numbers, DecimalsAreOnlyWhatAPersonWritesAsOne) {
  double v = 0;
  EXPECT_TRUE(parse_decimal("12", v));
  EXPECT_EQ(v, 12);
  EXPECT_TRUE(parse_decimal("-0.5", v));
  EXPECT_EQ(v, -0.5);
  EXPECT_TRUE(parse_decimal("1e-3", v));
  EXPECT_EQ(v, 1e-3);
  EXPECT_TRUE(parse_decimal(".5", v));
  EXPECT_TRUE(parse_decimal("1e-400", v));  // underflows to zero: finite
  EXPECT_EQ(v, 0);
  for (const char* bad : {"0x10", "inf", "nan", "-inf", " 1", "1 ", "+1", "1e", "1e400", "", "-", ".", "1..2", "1,5"})
    EXPECT_FALSE(parse_decimal(bad, v)) << bad;
}

TEST(Numbers, IntegersAreDigitsWithinTheirRange) {
  int64_t v = 0;
  EXPECT_TRUE(parse_integer("300", 0, 1000, v));
  EXPECT_EQ(v, 300);
  EXPECT_TRUE(parse_integer("-2", -5, 5, v));
  for (const char* bad : {"0x10", "1e3", "16.0", "1001", "-6", "", "99999999999999999999999"})
    EXPECT_FALSE(parse_integer(bad, -5, 1000, v)) << bad;
}

TEST(Numbers, ConversionsToIntegersAreChecked) {
  EXPECT_EQ(checked_floor(2.7, 0, 10, "x"), 2);
  EXPECT_THROW(checked_floor(1e300, 0, 1000000, "render --time"), Error);
  EXPECT_THROW(checked_floor(std::nan(""), 0, 10, "x"), Error);
  EXPECT_TRUE(is_integer_within(16, 0, 100));
  EXPECT_FALSE(is_integer_within(16.5, 0, 100));
  EXPECT_FALSE(is_integer_within(1e300, 0, 1e6));
}

TEST(Memory, TheBudgetFollowsTheEnvironmentAndTheAddressSpaceLimit) {
  uint64_t b = 0;
  EXPECT_TRUE(parse_size_bytes("512M", b));
  EXPECT_EQ(b, uint64_t(512) << 20);
  EXPECT_TRUE(parse_size_bytes("2GiB", b));
  EXPECT_EQ(b, uint64_t(2) << 30);
  EXPECT_FALSE(parse_size_bytes("lots", b));
  EXPECT_FALSE(parse_size_bytes("0", b));
  ::setenv("LEMAN_MEMORY_LIMIT", "64M", 1);
  EXPECT_EQ(memory_budget(), uint64_t(64) << 20);
  try {
    check_memory(double(uint64_t(1) << 30), "a grid", "increase the voxel size");
    FAIL();
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("a grid would need 1.0 GiB, more than the memory budget of 64.0 MiB: increase the voxel size"),
              std::string::npos) << m;
    EXPECT_NE(m.find("LEMAN_MEMORY_LIMIT"), std::string::npos);
  }
  EXPECT_NO_THROW(check_memory(1e6, "a grid", "-"));
  ::setenv("LEMAN_MEMORY_LIMIT", "a lot", 1);
  EXPECT_THROW(memory_budget(), Error);
  ::unsetenv("LEMAN_MEMORY_LIMIT");
  EXPECT_GT(memory_budget(), uint64_t(1) << 26);
}

TEST(Errors, ExcerptsAreShortAndValidUtf8) {
  EXPECT_EQ(excerpt("short"), "short");
  const std::string cut = excerpt(std::string(10'000'000, 'a'));
  EXPECT_LT(cut.size(), 120u);
  EXPECT_NE(cut.find("... (10000000 bytes)"), std::string::npos);
  EXPECT_EQ(excerpt("a\xff" "b\n"), "a\\xFFb\\x0A");
  EXPECT_EQ(excerpt("caf\xc3\xa9"), "caf\xc3\xa9");          // é stays
  EXPECT_EQ(excerpt("\xed\xa0\x80"), "\\xED\\xA0\\x80");      // a surrogate is not UTF-8
  EXPECT_EQ(utf8_sequence("\xf0\x9f\x98\x80", 0), 4u);
  EXPECT_EQ(utf8_sequence("\xc0\x80", 0), 0u);               // overlong
}
