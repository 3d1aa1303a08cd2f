// Private: the command line's own settings for glibc's malloc (docs/performance.md, "A fresh
// process: malloc and page faults").
#pragma once

#include <string>

namespace blobtex::detail {

// What glibc's malloc is asked for: transparent huge pages for its heaps and mapped blocks, and
// blocks up to 256 MiB from the heap (reused once freed) rather than fresh mappings. A fresh
// `blobtex render` of the demo then takes ~1 400 page faults instead of ~4 600, ~20% of its time.
inline constexpr const char* kMallocTunables = "glibc.malloc.hugetlb=1:glibc.malloc.mmap_threshold=268435456";

// The GLIBC_TUNABLES value to re-execute with, or "" to run as we are: when the variable is set
// at all (the user's own choice, or our re-execution) or something is preloaded (valgrind, a
// profiler or an allocator of its own, which a re-execution would escape or bypass).
std::string malloc_tunables_wanted(const char* glibc_tunables, const char* ld_preload);

// glibc reads GLIBC_TUNABLES only when a program starts. If malloc_tunables_wanted asks for them,
// sets the variable and re-executes this program (the file /proc/self/exe names) with the same
// arguments; returns only when it did not (another C library, a sanitizer build, no /proc, or exec
// failed). Call it first thing in main, before any thread exists.
void reexec_with_malloc_tunables(char** argv);

}  // namespace blobtex::detail
