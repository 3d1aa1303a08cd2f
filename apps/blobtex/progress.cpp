#include "progress.hpp"

#include <cstdio>
#include <mutex>
#include <unistd.h>

namespace blobtex::cli {

struct ProgressBar::State {
  std::string label;
  bool enabled = false;
  bool shown = false;
  int last_percent = -1;
  std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();
  std::mutex mutex;
};

ProgressBar::ProgressBar(std::string label, bool quiet) : state_(std::make_shared<State>()) {
  state_->label = std::move(label);
  state_->enabled = !quiet && ::isatty(STDERR_FILENO);
}

ProgressBar::~ProgressBar() { done(); }

Progress ProgressBar::callback() {
  Progress p;
  if (!state_->enabled) return p;
  auto state = state_;
  p.report = [state](double fraction) {
    std::lock_guard lock(state->mutex);
    const auto elapsed = std::chrono::steady_clock::now() - state->start;
    if (elapsed < std::chrono::seconds(1)) return;
    const int percent = static_cast<int>(100 * std::min(1.0, std::max(0.0, fraction)));
    if (percent == state->last_percent) return;
    state->last_percent = percent;
    state->shown = true;
    std::fprintf(stderr, "\rblobtex: %s %3d%%", state->label.c_str(), percent);
    std::fflush(stderr);
  };
  return p;
}

void ProgressBar::done() {
  std::lock_guard lock(state_->mutex);
  if (state_->shown) std::fprintf(stderr, "\r\033[K");
  state_->shown = false;
}

}  // namespace blobtex::cli
