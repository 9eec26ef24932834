// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Uninitialised scratch storage for large arrays of trivial values, on transparent huge pages where
/// the system offers them. A fresh 4 KB page costs a page fault on its first touch (7-8 us each in this
/// project's VM, most of a 150k-point scan's voxel grid); a buffer of half a huge page or more is
/// aligned to 2 MB and advised to use huge pages (MADV_HUGEPAGE; a no-op where they are off), so it
/// takes one fault per 2 MB instead.
#include <sys/mman.h>

#include <algorithm>
#include <cstddef>
#include <cstdlib>
#include <memory>
#include <new>
#include <type_traits>

namespace slidemap {

struct FreeDeleter {
  void operator()(void* p) const { std::free(p); }
};

template <typename T>
using ScratchBuffer = std::unique_ptr<T[], FreeDeleter>;

/// Storage for n values of T, not initialised. Throws std::bad_alloc.
template <typename T>
ScratchBuffer<T> scratch_buffer(std::size_t n) {
  static_assert(std::is_trivially_copyable_v<T> && std::is_trivially_destructible_v<T>,
                "scratch_buffer holds trivial values only");
  constexpr std::size_t kHuge = std::size_t{2} << 20;
  const std::size_t bytes = std::max<std::size_t>(n * sizeof(T), 1);
  void* p = nullptr;
  if (bytes >= kHuge / 2) {
    const std::size_t rounded = (bytes + kHuge - 1) / kHuge * kHuge;
    p = std::aligned_alloc(kHuge, rounded);
    if (p) ::madvise(p, rounded, MADV_HUGEPAGE);
  }
  if (!p) p = std::malloc(bytes);
  if (!p) throw std::bad_alloc();
  return ScratchBuffer<T>(static_cast<T*>(p));
}

}  // namespace slidemap
