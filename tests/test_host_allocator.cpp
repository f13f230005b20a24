#include <cstdlib>
#include <cstring>

#include <gtest/gtest.h>
#include <malloc.h>

#include "core/host_allocator.h"

namespace awm {
namespace {

TEST(HostAllocator, LargeBuffersComeFromTheHeapAndStayThere) {
  if (std::getenv("MALLOC_MMAP_MAX_") || std::getenv("MALLOC_TRIM_THRESHOLD_"))
    GTEST_SKIP() << "glibc malloc settings come from the environment";
#if defined(__SANITIZE_ADDRESS__)
  GTEST_SKIP() << "AddressSanitizer replaces glibc malloc (scripts/sanitize.sh)";
#endif
  ASSERT_TRUE(keep_freed_buffers_in_heap());
  const size_t bytes = size_t(64) << 20;  // above glibc's largest mmap threshold (32 MiB)
  const struct mallinfo2 before = mallinfo2();
  char* buffer = static_cast<char*>(std::malloc(bytes));
  ASSERT_NE(buffer, nullptr);
  std::memset(buffer, 1, bytes);
  const struct mallinfo2 during = mallinfo2();
  EXPECT_EQ(during.hblks, before.hblks) << "the buffer was mmapped";
  EXPECT_GE(during.arena, before.arena + bytes);
  std::free(buffer);
  const struct mallinfo2 after = mallinfo2();
  EXPECT_GE(after.arena, before.arena + bytes) << "the heap was trimmed after the free";
  EXPECT_GE(after.fordblks, bytes);
}

}  // namespace
}  // namespace awm
