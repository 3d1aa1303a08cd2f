// Output files that are never half-written: write to a temporary name, then rename.
#pragma once

#include <filesystem>
#include <functional>
#include <ostream>

namespace blobtex {

// Calls `write` with a stream on a temporary file beside `path`, then renames it over `path`.
// On any failure (exception, stream error) the temporary is removed, `path` is left untouched,
// and RunError is thrown (naming the file); exceptions from `write` are rethrown.
void write_atomically(const std::filesystem::path& path, const std::function<void(std::ostream&)>& write);

// Same for producers that write a file by name themselves (e.g. a library taking a path):
// `write` receives the temporary path to create.
void write_atomically_by_name(const std::filesystem::path& path,
                              const std::function<void(const std::filesystem::path& temporary)>& write);

// Throws RunError, naming `path`, when a file could not be written there at all: its folder is
// missing or not a folder, or `path` is a folder. Commands call it before their work, so that no
// one waits for a result that has nowhere to go (write_atomically still reports what fails later).
void check_destination(const std::filesystem::path& path);

}  // namespace blobtex
