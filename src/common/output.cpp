#include "blobtex/output.hpp"

#include "blobtex/common.hpp"

#include <atomic>
#include <fstream>
#include <unistd.h>
#include <utility>
#include <vector>

#include <tbb/task_arena.h>

namespace blobtex {
namespace fs = std::filesystem;

namespace {
// Finished files waiting for the end of their write_together call: (temporary, final).
using Staged = std::vector<std::pair<fs::path, fs::path>>;
thread_local Staged* open_group = nullptr;  // the outermost write_together of this thread

fs::path temporary_name(const fs::path& path) {
  static std::atomic<unsigned> counter{0};
  fs::path tmp = path;
  tmp += ".tmp" + std::to_string(::getpid()) + "-" + std::to_string(counter++);
  return tmp;
}
}  // namespace

void write_atomically_by_name(const fs::path& path, const std::function<void(const fs::path&)>& write) {
  std::error_code existing;
  if (fs::exists(path, existing) && !fs::is_regular_file(path, existing))  // side files too (.mtl, _texture.png)
    throw InputError(path.string() + ": cannot write: not a regular file (the output replaces its file)");
  const fs::path tmp = temporary_name(path);
  try {
    write(tmp);
    if (open_group) {  // renamed with the rest of its group
      open_group->emplace_back(tmp, path);
      return;
    }
    std::error_code ec;
    fs::rename(tmp, path, ec);
    if (ec) throw RunError(path.string() + ": cannot write: " + ec.message());
  } catch (...) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    throw;
  }
}

void check_destination(const fs::path& path) {
  std::error_code ec;
  const fs::path folder = path.parent_path().empty() ? fs::path(".") : path.parent_path();
  if (!fs::exists(folder, ec)) throw InputError(path.string() + ": cannot write: the folder " + folder.string() + " does not exist");
  if (!fs::is_directory(folder, ec)) throw InputError(path.string() + ": cannot write: " + folder.string() + " is not a folder");
  if (fs::is_directory(path, ec)) throw InputError(path.string() + ": cannot write: it is a folder");
  // The file is written beside it and renamed over it: that would replace a device (/dev/null)
  // or a FIFO by a regular file. Refuse anything but a regular file (or a symlink to one).
  if (fs::exists(path, ec) && !fs::is_regular_file(path, ec))
    throw InputError(path.string() + ": cannot write: not a regular file (the output replaces its file)");
}

void write_atomically(const fs::path& path, const std::function<void(std::ostream&)>& write) {
  write_atomically_by_name(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw RunError(path.string() + ": cannot create file");
    write(out);
    out.flush();
    if (!out) throw RunError(path.string() + ": write failed");
  });
}

void write_together(const std::function<void()>& write) {
  if (open_group) {  // inside another: lands with it
    tbb::this_task_arena::isolate(write);
    return;
  }
  Staged staged;
  open_group = &staged;
  const auto discard = [&] {
    open_group = nullptr;
    std::error_code ignored;
    for (const auto& [tmp, path] : staged) fs::remove(tmp, ignored);
  };
  try {
    tbb::this_task_arena::isolate(write);
  } catch (...) {
    discard();
    throw;
  }
  open_group = nullptr;
  for (std::size_t i = 0; i < staged.size(); ++i) {
    std::error_code ec;
    fs::rename(staged[i].first, staged[i].second, ec);
    if (ec) {
      const std::string failed = staged[i].second.string();
      staged.erase(staged.begin(), staged.begin() + static_cast<std::ptrdiff_t>(i));  // those are in place
      discard();
      throw RunError(failed + ": cannot write: " + ec.message());
    }
  }
}

}  // namespace blobtex
