// Rasterizer throughput on its own (the mesh is built and textured once, outside the timing):
// samples shaded and triangles drawn per second at 800×600, 4 samples per pixel, on 1 and 2
// threads (tbb::global_control), to show both cores busy. rasterize_scene builds the scene's
// textures in each render, as `blobtex render` and `export` do; rasterize_frame takes them
// built, as each frame of an animation does. And building a texture (pattern and mip pyramid),
// and baking Figure 6's color-blend layers into an atlas (what `export` to .glb/.obj adds).
//   build/bench/bench_render [--benchmark_filter=demo]
#include "blobtex/atlas.hpp"
#include "blobtex/pipeline.hpp"
#include "blobtex/texture.hpp"

#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include <map>
#include <memory>
#include <string>

namespace {

using namespace blobtex;

struct Prepared {
  Scene scene;
  TexturedMesh mesh;
};

const Prepared& prepare(const std::string& file) {
  static std::map<std::string, std::unique_ptr<Prepared>> cache;
  auto& slot = cache[file];
  if (!slot) {
    slot = std::make_unique<Prepared>();
    slot->scene = load_scene(file);
    PipelineSettings settings;
    settings.texture = slot->scene.texturing.support.has_value();
    slot->mesh = build_textured_mesh(slot->scene, settings);
  }
  return *slot;
}

void rasterize_scene(benchmark::State& state, const std::string& file, int threads) {
  const Prepared& p = prepare(file);
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
  double fragments = 0, triangles = 0;
  for (auto _ : state) {
    RenderStats stats;
    const Image image = render_textured_mesh(p.scene, p.mesh, 800, 600, {}, &stats);
    benchmark::DoNotOptimize(image.rgb.data());
    fragments += double(stats.fragments_shaded);
    triangles += double(stats.triangles_drawn);
  }
  state.counters["samples/s"] = benchmark::Counter(fragments, benchmark::Counter::kIsRate);
  state.counters["triangles/s"] = benchmark::Counter(triangles, benchmark::Counter::kIsRate);
  state.counters["threads"] = double(tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism));
}

// As above with the textures built once, outside the timing (an animation's frames).
void rasterize_frame(benchmark::State& state, const std::string& file, int threads) {
  const Prepared& p = prepare(file);
  const TextureSet textures = load_textures(p.scene);
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
  double fragments = 0;
  for (auto _ : state) {
    RenderStats stats;
    const Image image = render_textured_mesh(p.scene, p.mesh, textures, 800, 600, {}, &stats);
    benchmark::DoNotOptimize(image.rgb.data());
    fragments += double(stats.fragments_shaded);
  }
  state.counters["samples/s"] = benchmark::Counter(fragments, benchmark::Counter::kIsRate);
  state.counters["threads"] = double(tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism));
}

const std::string demo = BLOBTEX_SOURCE_DIR "/scenes/demo.json";

// A 16×8-cell pattern: a 1024×512 level 0 and its 11-level pyramid (the demo's checker, or a
// skin's cells: its 5 × 5 points' distances a texel).
void texture_build(benchmark::State& state, const TexturePattern& pattern, int threads) {
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
  TextureSpec spec;
  spec.pattern = pattern;
  double texels = 0;
  for (auto _ : state) {
    const Texture t(spec);
    texels += double(t.width()) * t.height();
    benchmark::DoNotOptimize(t.level(0).rgb.data());
  }
  state.counters["level0_texels/s"] = benchmark::Counter(texels, benchmark::Counter::kIsRate);
  state.counters["threads"] = double(tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism));
}

const std::string fig06 = BLOBTEX_SOURCE_DIR "/scenes/paper/fig06.json";

// bake_atlas over the textured mesh (built once, outside the timing): texels and triangles a second.
void atlas_bake(benchmark::State& state, const std::string& file, int threads) {
  const Prepared& p = prepare(file);
  const TextureSet textures = load_textures(p.scene);
  const RasterInput input = raster_input(p.scene, p.mesh, textures);
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
  double texels = 0, triangles = 0;
  for (auto _ : state) {
    const BakedAtlas atlas = bake_atlas(input);
    benchmark::DoNotOptimize(atlas.image.rgb.data());
    texels += double(atlas.image.width) * atlas.image.height;
    triangles += double(atlas.mesh.triangles.size());
  }
  state.counters["texels/s"] = benchmark::Counter(texels, benchmark::Counter::kIsRate);
  state.counters["triangles/s"] = benchmark::Counter(triangles, benchmark::Counter::kIsRate);
  state.counters["layers"] = double(input.layers.size());
  state.counters["threads"] = double(tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism));
}

}  // namespace

BENCHMARK_CAPTURE(rasterize_scene, demo_800x600_1thread, demo, 1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(rasterize_scene, demo_800x600_2threads, demo, 2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(rasterize_frame, demo_800x600_1thread, demo, 1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(rasterize_frame, demo_800x600_2threads, demo, 2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(texture_build, checker_16x8_1thread, CheckerPattern{16, 8}, 1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(texture_build, checker_16x8_2threads, CheckerPattern{16, 8}, 2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(texture_build, skin_16x8_1thread, SkinPattern{}, 1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(texture_build, skin_16x8_2threads, SkinPattern{}, 2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(atlas_bake, fig06_1thread, fig06, 1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(atlas_bake, fig06_2threads, fig06, 2)->Unit(benchmark::kMillisecond)->UseRealTime();

BENCHMARK_MAIN();
