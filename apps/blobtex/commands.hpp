// The CLI's subcommands: each parses nothing, calls the library, prints.
#pragma once

#include <optional>
#include <string>

namespace blobtex::cli {

// Options shared by the subcommands, as parsed by main.cpp.
struct Options {
  std::string scene;
  std::string output;
  std::optional<double> time;
  std::optional<int> resolution;
  std::optional<int> width, height;
  std::string renderer = "raster";
  bool trajectories = false;
  int every = 1;
  bool json = false;
  bool sliding = false;
  bool quiet = false;
};

int run_render(const Options& o);
int run_export(const Options& o);
int run_trace(const Options& o);
int run_stats(const Options& o);

}  // namespace blobtex::cli
