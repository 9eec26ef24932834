// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// The process's heap on transparent huge pages where the system offers them (THP in madvise mode;
/// a no-op where THP is off or the C library is not glibc): one page fault per 2 MiB of heap touched
/// instead of one per 4 KiB. In this project's VMs a page fault costs 7-8 us of CPU, and a 150k-point
/// pair's slide registration took ~3,700 of them (docs/decisions.md, docs/benchmarks.md).
/// The main heap grows in 64 MiB steps of address space (only the pages touched become memory) and is
/// advised once; each worker thread of the task scheduler advises the heap of its own malloc arena when
/// it first joins. Process setup only: the command line owns one for its lifetime.
#include <tbb/task_scheduler_observer.h>

#ifdef __GLIBC__
#include <malloc.h>
#include <sys/mman.h>
#include <unistd.h>
#endif

#include <cstdint>
#include <cstdlib>

namespace slidemap::app {

class HugePageHeap : public tbb::task_scheduler_observer {
 public:
  HugePageHeap() {
#ifdef __GLIBC__
    mallopt(M_TOP_PAD, 64 << 20);
    constexpr std::size_t kProbe = 256 << 10;  // more than the heap's first 132 KiB: it grows the heap
    if (void* probe = std::malloc(kProbe)) {
      const auto lo = reinterpret_cast<std::uintptr_t>(probe);
      std::free(probe);
      // The probe's end held the heap's free-space header: advised from the 2 MiB boundary past it.
      main_lo_ = align_up(lo + kProbe + 64);
      const auto hi = reinterpret_cast<std::uintptr_t>(sbrk(0));
      if (hi > main_lo_) {
        madvise(reinterpret_cast<void*>(main_lo_), hi - main_lo_, MADV_HUGEPAGE);
        main_skip_ = skip_to(lo, main_lo_);
      }
    }
    observe(true);
#endif
  }
  ~HugePageHeap() override {
    observe(false);
    std::free(main_skip_);
  }
  HugePageHeap(const HugePageHeap&) = delete;
  HugePageHeap& operator=(const HugePageHeap&) = delete;

  void on_scheduler_entry(bool is_worker) override {
#ifdef __GLIBC__
    thread_local bool advised = false;
    if (!is_worker || advised) return;
    advised = true;
    // A thread's arena is a heap of glibc's HEAP_MAX_SIZE (64 MiB on 64-bit systems) aligned to its
    // size, grown in place; advising the whole reservation covers its later growth.
    constexpr std::uintptr_t kArenaHeap = std::uintptr_t{64} << 20;
    void* probe = std::malloc(64);
    if (!probe) return;
    const auto at = reinterpret_cast<std::uintptr_t>(probe);
    std::free(probe);
    if (at >= main_lo_ && at < reinterpret_cast<std::uintptr_t>(sbrk(0))) return;  // the main heap
    const std::uintptr_t heap = at & ~(kArenaHeap - 1);
    madvise(reinterpret_cast<void*>(heap), kArenaHeap, MADV_HUGEPAGE);
    [[maybe_unused]] static thread_local void* skipped = nullptr;
    skipped = skip_to(at, align_up(at));
#else
    (void)is_worker;
#endif
  }

 private:
  /// The 2 MiB range a heap's first block sits in already holds small pages (the heap's own header),
  /// and a range that does cannot become a huge page: the free space from `at` up to the range's end
  /// is taken by a block that is never touched (address space only; a worker's is never freed, the
  /// main heap's at exit), so later blocks start on huge pages. Returns the block: kept, so that the
  /// call is not optimised away.
  static void* skip_to(std::uintptr_t at, std::uintptr_t boundary) {
    constexpr std::uintptr_t kChunkOverhead = 64;
    return boundary > at + 2 * kChunkOverhead ? std::malloc(boundary - at - 2 * kChunkOverhead) : nullptr;
  }
  static std::uintptr_t align_up(std::uintptr_t a) {
    constexpr std::uintptr_t kHuge = std::uintptr_t{2} << 20;
    return (a + kHuge - 1) & ~(kHuge - 1);
  }
  std::uintptr_t main_lo_ = 0;  ///< where the main heap's advised range starts
  void* main_skip_ = nullptr;
};

}  // namespace slidemap::app
