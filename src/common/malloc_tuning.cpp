#include "common/malloc_tuning.hpp"

#include <cstdlib>

#if defined(__linux__) && defined(__GLIBC__)
#include <climits>
#include <unistd.h>
#endif

namespace blobtex::detail {

std::string malloc_tunables_wanted(const char* glibc_tunables, const char* ld_preload) {
  if (glibc_tunables != nullptr) return "";
  if (ld_preload != nullptr && *ld_preload != '\0') return "";
  return kMallocTunables;
}

void reexec_with_malloc_tunables(char** argv) {
  // A sanitizer's runtime has its own allocator: the tunables would change nothing.
#if defined(__linux__) && defined(__GLIBC__) && !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
  if (argv == nullptr || argv[0] == nullptr) return;
  const std::string tunables = malloc_tunables_wanted(std::getenv("GLIBC_TUNABLES"), std::getenv("LD_PRELOAD"));
  if (tunables.empty()) return;
  // The binary's own path, not /proc/self/exe itself: the process is named after the file it
  // executes, and would show as "exe" in ps and top (and escape `pkill blobtex`).
  char self[PATH_MAX];
  const ssize_t length = readlink("/proc/self/exe", self, sizeof self - 1);
  if (length <= 0) return;
  self[length] = '\0';
  // Set before the exec, so that the new image finds it and does not re-execute again.
  if (setenv("GLIBC_TUNABLES", tunables.c_str(), 1) != 0) return;
  execv(self, argv);
  unsetenv("GLIBC_TUNABLES");  // exec failed (the file gone, say): run on as we are, children as they were
#else
  (void)argv;
#endif
}

}  // namespace blobtex::detail
