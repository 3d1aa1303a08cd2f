// Seconds per frame of the paper's Figure 10 and 11 animations at 640×480, with each renderer,
// on 1 and 2 threads (tbb::global_control):
//   build-anim/bench/bench_animation [--benchmark_filter=fig10]
// `frame/…` renders one frame at a time (the parallelism inside a frame only); `frames/…` calls
// render_frames on 4 frames (frames in parallel too) and reports seconds per frame. Wall-clock
// time (UseRealTime): the work runs on TBB worker threads. Each benchmark first renders untimed
// (one frame; one 4-frame call): a process's first frame pays for its first touch of memory
// (~25 ms of page faults on fig10, and on 2 threads the faults queue on the process's memory
// map), which an animation pays once, not per frame.
#include "blobtex/animation.hpp"

#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <unistd.h>

namespace {

using namespace blobtex;
namespace fs = std::filesystem;

constexpr int kWidth = 640, kHeight = 480;

const Scene* scene(const std::string& name) {
  static std::map<std::string, std::unique_ptr<Scene>> cache;
  auto& slot = cache[name];
  if (!slot) {
    const fs::path file = fs::path(BLOBTEX_SOURCE_DIR) / "scenes/paper" / name;
    if (!fs::exists(file)) return nullptr;
    slot = std::make_unique<Scene>(load_scene(file));
  }
  return slot.get();
}

void per_frame(benchmark::State& state, const std::string& name, Renderer renderer, int threads) {
  const Scene* s = scene(name);
  if (!s) return state.SkipWithError(("missing scene " + name).c_str());
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
  const AnimationSettings anim = animation_of(*s);
  int frame = anim.frames / 2;
  benchmark::DoNotOptimize(render_frame(*s, anim.time_of_frame(0), renderer, kWidth, kHeight).rgb.data());
  for (auto _ : state) {
    const Image image = render_frame(*s, anim.time_of_frame(frame), renderer, kWidth, kHeight);
    benchmark::DoNotOptimize(image.rgb.data());
    frame = (frame + 5) % anim.frames;  // a different pose each time
  }
  state.counters["s_per_frame"] = benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate |
                                                                                    benchmark::Counter::kInvert);
}

void frames(benchmark::State& state, const std::string& name, Renderer renderer, int threads) {
  const Scene* s = scene(name);
  if (!s) return state.SkipWithError(("missing scene " + name).c_str());
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
  const fs::path dir = fs::temp_directory_path() / ("blobtex-bench-anim-" + std::to_string(::getpid()));
  FrameSettings settings;
  settings.first = 8;
  settings.last = 12;
  settings.renderer = renderer;
  settings.width = kWidth;
  settings.height = kHeight;
  settings.output_dir = dir;
  FrameSettings warm = settings;
  warm.first = 0, warm.last = 4;
  benchmark::DoNotOptimize(render_frames(*s, warm).files.data());
  for (auto _ : state) benchmark::DoNotOptimize(render_frames(*s, settings).files.data());
  fs::remove_all(dir);
  const double count = double(state.iterations()) * (settings.last - settings.first);
  state.counters["s_per_frame"] =
      benchmark::Counter(count, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

void register_all() {
  for (const char* fig : {"fig10", "fig11"})
    for (Renderer r : {Renderer::raster, Renderer::ray})
      for (int threads : {1, 2}) {
        const std::string tag = std::string(fig) + "/" + (r == Renderer::ray ? "ray" : "raster") + "/threads:" +
                                std::to_string(threads);
        const std::string file = std::string(fig) + ".json";
        const int iterations = r == Renderer::ray ? 1 : 3;
        benchmark::RegisterBenchmark(("frame/" + tag).c_str(), per_frame, file, r, threads)
            ->Unit(benchmark::kSecond)->UseRealTime()->Iterations(iterations);
        benchmark::RegisterBenchmark(("frames/" + tag).c_str(), frames, file, r, threads)
            ->Unit(benchmark::kSecond)->UseRealTime()->Iterations(1);
      }
}

}  // namespace

int main(int argc, char** argv) {
  register_all();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
