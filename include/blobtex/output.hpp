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

// Throws InputError (bad usage), naming `path`, when a file could not be written there at all: its
// folder is missing or not a folder, `path` is a folder, or it exists and is not a regular file
// (the rename would replace a device or FIFO). Commands call it before their work, so that no one
// waits for a result that has nowhere to go (write_atomically still reports what fails later).
void check_destination(const std::filesystem::path& path);

// Files that belong together (a mesh, its material, its texture image) land together or not at
// all: runs `write`, and the files that write_atomically and write_atomically_by_name finish on
// this thread meanwhile stay at their temporary names until `write` returns; then they are
// renamed into place, in the order written. If `write` throws, they are removed and the files
// already there stay as they were, all of them. Nested calls land with the outermost one. The
// work runs isolated (tbb::this_task_arena::isolate), so that while it waits in a parallel loop
// this thread takes no unrelated task whose files would join the group.
void write_together(const std::function<void()>& write);

}  // namespace blobtex
