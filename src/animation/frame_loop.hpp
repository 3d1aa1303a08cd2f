// Private: what the animation's frame sequences share (PNG frames, mesh files, the .glb flipbook).
#pragma once

#include "blobtex/common.hpp"
#include "blobtex/pipeline.hpp"
#include "blobtex/scene.hpp"

#include <atomic>
#include <functional>
#include <optional>

namespace blobtex {

// The scene's surface at `time`, textured when `texture` (build_textured_mesh).
TexturedMesh frame_mesh(const Scene& scene, double time, std::optional<int> resolution, bool texture,
                        const Progress& progress);

// InputError unless [first, last) is a non-empty range of the animation's `frames`.
void check_range(const Scene& scene, int first, int last, int frames);

// Runs frame(k, progress) for k in [0, n), frames in parallel, one per thread (each isolated, so
// that frames finish in about the order they started), and reports the mean of their progress.
// Returns the sum of the frames' particle counts. Throws Cancelled when `cancel` (else
// progress.cancel) is raised.
TraceCounts for_each_frame(int n, const Progress& progress, const std::atomic<bool>* cancel,
                           const std::function<TraceCounts(int, const Progress&)>& frame);

}  // namespace blobtex
