// Private: asks the kernel to back a large, not yet touched buffer with 2 MiB pages.
#pragma once

#include <cstddef>

namespace blobtex::detail {

// madvise(MADV_HUGEPAGE) on the whole 2 MiB pages inside [data, data + bytes), if any; off
// Linux, nothing. Call it before the buffer's pages are first written: a fresh process
// (`blobtex export`) otherwise takes one page fault per 4 KiB of its mesh buffers, ~11 600 of
// them on bench_blobs_64 at 256³ (4 900 with it).
void advise_huge_pages(const void* data, std::size_t bytes);

}  // namespace blobtex::detail
