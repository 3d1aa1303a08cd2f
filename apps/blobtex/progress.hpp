// A one-line progress display on stderr: only on a terminal, only after the first second.
#pragma once

#include "blobtex/common.hpp"

#include <chrono>
#include <memory>
#include <string>

namespace blobtex::cli {

class ProgressBar {
 public:
  ProgressBar(std::string label, bool quiet);
  ~ProgressBar();
  Progress callback();  // the library-side callback (thread-safe)
  void done();

 private:
  struct State;
  std::shared_ptr<State> state_;
};

}  // namespace blobtex::cli
