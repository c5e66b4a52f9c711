#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "index_builder/index_lock.hpp"
#include "index_builder/reference_id.hpp"
#include "tests/support/temp_folder.hpp"

namespace jaguar {
namespace {

namespace fs = std::filesystem;

class IndexLockTest : public test::TempFolderTest {};

TEST_F(IndexLockTest, ASecondWriterIsRefusedNamingTheFirst) {
  const std::string index = (dir_ / "refs.jgi").string();
  IndexLock first = IndexLock::acquire(index, "jaguar-server (pid 1)");
  EXPECT_TRUE(first.held());
  // flock(2) locks belong to an open file: a second open conflicts, in this process as in another.
  try {
    IndexLock second = IndexLock::acquire(index, "jaguar-index (pid 2)");
    ADD_FAILURE() << "a second writer took the lock";
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("refs.jgi is being updated by jaguar-server (pid 1)"), std::string::npos) << what;
    EXPECT_NE(what.find("POST, PATCH or DELETE under /v1/images"), std::string::npos) << what;
  }
  // Another index in the same folder has a lock of its own.
  EXPECT_TRUE(IndexLock::acquire((dir_ / "other.jgi").string(), "x").held());
  first = IndexLock();  // released
  EXPECT_TRUE(IndexLock::acquire(index, "jaguar-index (pid 2)").held());
}

TEST_F(IndexLockTest, TakingTheLockRemovesACrashedWritersTemporaries) {
  const fs::path index = dir_ / "refs.jgi";
  std::ofstream(index) << "the index";
  std::ofstream(dir_ / ".refs.jgi.tmp.123") << "half a write";
  std::ofstream(dir_ / ".refs.jgi.tmp.456") << "another";
  std::ofstream(dir_ / ".other.jgi.tmp.789") << "another index's";
  const IndexLock lock = IndexLock::acquire(index.string(), "test");
  EXPECT_EQ(lock.removedTemporaries(), 2);
  EXPECT_FALSE(fs::exists(dir_ / ".refs.jgi.tmp.123"));
  EXPECT_FALSE(fs::exists(dir_ / ".refs.jgi.tmp.456"));
  EXPECT_TRUE(fs::exists(dir_ / ".other.jgi.tmp.789"));
  EXPECT_TRUE(fs::exists(index));
  EXPECT_EQ(indexLockPath(index.string()), (dir_ / ".refs.jgi.lock").string());
}

TEST(ReferenceIdTest, UTF8IsCheckedStrictly) {
  EXPECT_TRUE(isValidUtf8(""));
  EXPECT_TRUE(isValidUtf8("plain ascii"));
  EXPECT_TRUE(isValidUtf8("caf\xc3\xa9 \xe2\x82\xac \xf0\x9f\x93\x9a"));  // 2, 3 and 4 bytes
  EXPECT_FALSE(isValidUtf8("\xff\xfe"));
  EXPECT_FALSE(isValidUtf8("\x80"));              // a continuation byte first
  EXPECT_FALSE(isValidUtf8("\xc0\xaf"));          // overlong '/'
  EXPECT_FALSE(isValidUtf8("\xe0\x80\xaf"));      // overlong, 3 bytes
  EXPECT_FALSE(isValidUtf8("\xed\xa0\x80"));      // a surrogate
  EXPECT_FALSE(isValidUtf8("\xf4\x90\x80\x80"));  // past U+10FFFF
  EXPECT_FALSE(isValidUtf8("\xe2\x82"));          // cut short
  EXPECT_FALSE(isValidUtf8("ab\xc3"));            // cut short at the end
  EXPECT_FALSE(isValidUtf8("\xc3\x28"));          // not a continuation
}

TEST(ReferenceIdTest, IdsAndNamesThatCannotBeStoredAreNamed) {
  EXPECT_EQ(referenceIdProblem("cover-1"), "");
  EXPECT_EQ(referenceIdProblem("livres/caf\xc3\xa9"), "");
  EXPECT_EQ(referenceIdProblem(""), "the id is empty");
  EXPECT_EQ(referenceIdProblem("\xff\xfe"), "the id is not valid UTF-8");
  EXPECT_EQ(referenceIdProblem("a\tb"), "the id contains a control character");
  EXPECT_EQ(referenceIdProblem("a\x7f"), "the id contains a control character");
  EXPECT_EQ(referenceIdProblem("a\xc2\x85"), "the id contains a control character");  // C1: NEL
  EXPECT_EQ(referenceIdProblem(std::string(kMaxIdBytes, 'a')), "");
  EXPECT_EQ(referenceIdProblem(std::string(kMaxIdBytes + 1, 'a')), "the id is longer than 256 bytes");
  EXPECT_EQ(referenceNameProblem(""), "");
  EXPECT_EQ(referenceNameProblem("A Title \xe2\x80\x94 Vol. 2"), "");
  EXPECT_EQ(referenceNameProblem("\xc3"), "the name is not valid UTF-8");
  EXPECT_EQ(referenceNameProblem(std::string(kMaxNameBytes + 1, 'a')), "the name is longer than 1024 bytes");
}

}  // namespace
}  // namespace jaguar
