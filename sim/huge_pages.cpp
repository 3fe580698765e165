// Large allocations on transparent huge pages. The program's global operator new is this one: it
// takes memory from malloc, as the library's does, and asks the kernel (madvise MADV_HUGEPAGE)
// to back any allocation of 2 MiB or more with 2 MiB pages, before anything touches it. Why: a
// bed of 300,000 grains keeps some 130 MB of arrays that each pass walks through, some 33,000
// pages of 4 KiB, many more than a core's TLB holds (a few thousand), so the pass likely waits on
// walks of the page tables. On huge pages that bed ran 13 % faster, 100,000 grains 7 % (BENCHMARKS.md,
// session 17). The advice changes where memory lies, never what is computed. Where the kernel's
// transparent huge pages are off (/sys/kernel/mm/transparent_hugepage/enabled: never), or the
// advice fails, the memory stays on small pages; where huge pages are scarce the kernel may first
// compact memory (its defrag setting).
// Each such allocation is a mapping of its own (M_MMAP_THRESHOLD fixed at 2 MiB): by default
// malloc raises that threshold after freeing a large block, and would then serve the next ones
// from memory already touched, on small pages.
// The library's other forms (new[], the nothrow and sized forms) call this one; its operator
// delete frees with free().
#include <malloc.h>
#include <sys/mman.h>

#include <cstdint>
#include <cstdlib>
#include <new>

namespace {
constexpr std::size_t kHugePageBytes = std::size_t(2) << 20;  // x86-64's
constexpr std::uintptr_t kPageBytes = 4096;

const bool kOwnMappings = mallopt(M_MMAP_THRESHOLD, int(kHugePageBytes)) == 1;

void advise_huge_pages(void* p, std::size_t bytes) {
  const std::uintptr_t a = reinterpret_cast<std::uintptr_t>(p);
  const std::uintptr_t lo = (a + kPageBytes - 1) & ~(kPageBytes - 1), hi = (a + bytes) & ~(kPageBytes - 1);
  if (hi > lo) madvise(reinterpret_cast<void*>(lo), hi - lo, MADV_HUGEPAGE);  // advice: a failure is harmless
}
}  // namespace

void* operator new(std::size_t bytes) {
  for (;;) {
    if (void* p = std::malloc(bytes > 0 ? bytes : 1)) {
      if (bytes >= kHugePageBytes) advise_huge_pages(p, bytes);
      return p;
    }
    const std::new_handler handler = std::get_new_handler();
    if (!handler) throw std::bad_alloc();
    handler();
  }
}

void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
