// Private: what the animation's frame sequences share (PNG frames, mesh files, the .glb flipbook).
#pragma once

#include "blobtex/common.hpp"
#include "blobtex/pipeline.hpp"
#include "blobtex/scene.hpp"

#include <atomic>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

namespace blobtex {

// The scene's surface at `time`, textured when `texture` (build_textured_mesh).
TexturedMesh frame_mesh(const Scene& scene, double time, std::optional<int> resolution, bool texture,
                        const Progress& progress);

// InputError unless [first, last) is a non-empty range of the animation's `frames`.
void check_range(const Scene& scene, int first, int last, int frames);

// Runs frame(k, progress) for k in [0, n), frames in parallel, one per thread (each isolated, so
// that frames finish in about the order they started), and reports the mean of their progress.
// Returns the sum of the frames' particle counts; `per_frame` (optional) receives each frame's.
// Throws Cancelled when `cancel` (else progress.cancel) is raised.
TraceCounts for_each_frame(int n, const Progress& progress, const std::atomic<bool>* cancel,
                           const std::function<TraceCounts(int, const Progress&)>& frame,
                           std::vector<TraceCounts>* per_frame = nullptr);

// The lost_particles_hint (or surface_warning) of the lowest frame that has one, whatever order
// frames finish in. A hint measures the frame's mesh (~0.1 s at 256³): only frames below any hint
// so far ask for one (wanted), and the lowest frame with losses always does, since none below it
// has a hint.
class FirstHint {
 public:
  bool wanted(int frame) {
    const std::lock_guard<std::mutex> lock(mutex_);
    return frame_ < 0 || frame < frame_;
  }
  void offer(int frame, const std::string& hint) {
    if (hint.empty()) return;
    const std::lock_guard<std::mutex> lock(mutex_);
    if (frame_ < 0 || frame < frame_) frame_ = frame, text_ = hint;
  }
  std::string text() const { return text_; }

 private:
  std::mutex mutex_;
  int frame_ = -1;
  std::string text_;
};

}  // namespace blobtex
