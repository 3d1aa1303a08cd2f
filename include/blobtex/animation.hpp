// Animation (issue 6): frame sequences, video assembly, the sliding measure of DESIGN §2, the
// comparison of texturing methods on one scene, and image strips for the paper's figures.
#pragma once

#include "blobtex/atlas.hpp"
#include "blobtex/common.hpp"
#include "blobtex/particles.hpp"
#include "blobtex/pipeline.hpp"
#include "blobtex/scene.hpp"
#include "blobtex/texture.hpp"
#include "blobtex/texturing.hpp"

#include <atomic>
#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace blobtex {

enum class Renderer { raster, ray };

// ---- Frames -------------------------------------------------------------------------------

// The scene's `animation`, or the format's default (0…1, 48 frames, 24 fps) when it has none.
AnimationSettings animation_of(const Scene& scene);

// DIR/frame_0000.png: the 4-digit index of the frame in the full animation (another
// `extension`, such as ".glb", for mesh sequences).
std::filesystem::path frame_path(const std::filesystem::path& dir, int frame, std::string_view extension = ".png");

// A scene whose camera is fixed over the whole animation: the scene itself when it has a
// camera, else a camera framing the surface's extent over every frame (sampled at up to 16
// frames of the full animation), so that frames of any slice agree.
Scene with_animation_camera(const Scene& scene, double aspect);
// The scene as a still at any time is framed: with_animation_camera for a scene with an
// `animation` and no camera, so that `render --time T` frames T as `animate` does; else itself.
Scene with_still_camera(const Scene& scene, double aspect);

// One frame at `time`: the rasterized textured mesh, or the ray tracer's image.
// `counts` (optional) receives the particle outcomes. `textures` (optional): the scene's
// textures already built (load_textures), for the rasterizer; otherwise it builds them.
// `resolution` (optional) overrides mesh.resolution. `lost_hint` (optional) receives
// lost_particles_hint of the frame's mesh (the ray tracer's: of its surface meshed for it), and
// `surface` (optional) its surface_warning.
Image render_frame(const Scene& scene, double time, Renderer renderer, int width, int height,
                   const Progress& progress = {}, TraceCounts* counts = nullptr,
                   const TextureSet* textures = nullptr, std::optional<int> resolution = std::nullopt,
                   std::string* lost_hint = nullptr, std::string* surface = nullptr);

struct FrameSettings {
  int first = 0;                    // first frame index rendered
  int last = -1;                    // one past the last; < 0: animation.frames
  Renderer renderer = Renderer::raster;
  std::optional<int> width, height; // unset: image.width / image.height
  std::optional<int> resolution;    // overrides mesh.resolution
  // Empty: a PNG image a frame. ".glb", ".ply" or ".obj": each frame's textured mesh instead
  // (export_textured_mesh; `renderer`, the size and the camera then play no part), a mesh
  // sequence for other tools.
  std::string mesh_format;
  MeshExportSettings mesh_export;   // with mesh_format: the atlas (.glb/.obj) and the up axis
  std::filesystem::path output_dir;
  Progress progress;                // fraction of [first, last) done
  const std::atomic<bool>* cancel = nullptr;  // raise to stop (throws Cancelled)
};

struct FramesResult {
  std::vector<std::filesystem::path> files;  // in frame order
  TraceCounts counts;                        // particles over all frames
  std::vector<TraceCounts> frame_counts;     // each frame's, in frame order
  std::string lost_hint;                     // the first frame's lost_particles_hint that has one
  std::string surface_warning;               // the first frame's surface_warning that has one
  double seconds = 0;
};

// What kind of file `path` is named like, by its extension (any case): "an image" (.png .jpg
// .jpeg), "a video" (.mp4 .gif .webm .mov .mkv .avi) or "a mesh" (.glb .gltf .obj .ply .mtl
// .stl .fbx); empty for none. A folder so named is nearly always a file meant.
std::string_view file_kind(const std::filesystem::path& path);

// InputError (before any frame) unless `dir` can hold a frame sequence: not named like a file
// (file_kind), not an existing file, and its nearest existing ancestor a folder.
void check_frames_folder(const std::filesystem::path& dir);

// Renders frames [first, last) at AnimationSettings::time_of_frame(i) to DIR/frame_NNNN.png
// (or writes their meshes to DIR/frame_NNNN.glb …, see FrameSettings::mesh_format),
// frames in parallel, one per thread (each frame's meshing, texturing and rendering are parallel
// too and help out once frames run short); the bytes of a frame depend neither on the slice nor
// on the thread count. Each PNG is written to a temporary
// name and renamed. InputError for a bad range, a mesh format the scene's meshes cannot take or
// a folder check_frames_folder refuses (before any frame); RunError when the folder cannot be made.
FramesResult render_frames(const Scene& scene, const FrameSettings& settings);

// Settings of export_mesh_animation.
struct MeshAnimationSettings {
  int first = 0;                    // first frame index written
  int last = -1;                    // one past the last; < 0: animation.frames
  std::optional<int> resolution;    // overrides mesh.resolution
  AtlasSettings atlas;              // a color-blend scene's baked atlas, one a frame
  bool y_up = false;                // the camera's up turned to +Y in the vertex data, not the root node
  bool quantize = false;            // KHR_mesh_quantization (MeshExportSettings::quantize)
  Progress progress;                // fraction of [first, last) done
  const std::atomic<bool>* cancel = nullptr;  // raise to stop (throws Cancelled)
};

// What export_mesh_animation wrote.
struct MeshAnimationFile {
  int frames = 0;
  std::size_t vertices = 0, triangles = 0;  // over all frames
  int images = 0;                           // embedded images (one texture, or an atlas a frame)
  double duration = 0;                      // the clip's length in seconds: frames / fps
  TraceCounts counts;                       // particles over all frames
  std::vector<TraceCounts> frame_counts;    // each frame's, in frame order
  std::string lost_hint;                    // the first frame's lost_particles_hint that has one
  std::string surface_warning;              // the first frame's surface_warning that has one
  double seconds = 0;
};

// Writes frames [first, last) as one animated .glb, a flipbook: each frame's textured mesh, as
// export_textured_mesh writes it to .glb, on its own node, shown in turn at the animation's fps
// by STEP scale keys (frame k from k/fps to (k+1)/fps); without playback, viewers show the first.
// Frames share the scene's texture image; a color-blend scene bakes an atlas a frame. Frames are
// meshed in parallel as in render_frames, and the file is written once, through a temporary
// name. InputError for a bad range or a path that does not end in .glb (before any frame).
MeshAnimationFile export_mesh_animation(const Scene& scene, const std::filesystem::path& path,
                                        const MeshAnimationSettings& settings);

// The ffmpeg binary on PATH, if any.
std::optional<std::filesystem::path> find_ffmpeg();

// Assembles DIR/frame_NNNN.png for frames [first, first + count) into `out` (.mp4: H.264,
// yuv420p, odd sides padded to even with `pad`, the scene's background; .gif: a palette
// generated from the frames, then applied). Written to a temporary name beside `out`, then
// renamed. InputError: unknown extension or a missing frame; RunError: ffmpeg missing or
// failing (its last message quoted).
void assemble_video(const std::filesystem::path& dir, int first, int count, double fps,
                    const std::filesystem::path& out, const Color& pad = Color(0, 0, 0));

// The frames that lost the most particles, (frame index in the animation, particles lost), most
// first (ties: the earlier frame), at most `count`, none that lost nothing. `frames` are the
// counts of frames first, first + 1, … (FramesResult::frame_counts).
std::vector<std::pair<int, long long>> frames_losing_most(std::span<const TraceCounts> frames, int first,
                                                          int count = 3);

// ---- Times outside the animation -----------------------------------------------------------------

// The times over which the scene's keys change: the earliest first key and the latest last key
// of every keyed transform (nodes, their supports, texturing.support) and texture placement;
// unset when nothing is keyed, so that the scene is the same at every time.
std::optional<std::pair<double, double>> key_span(const Scene& scene);

// A warning, empty when none, for a still at `time` outside the scene's `animation` (none for a
// scene without one, or without keys): "<file>: <label> is outside the animation (a … b); " and
// what the keys do there (each holds its first or last key's values outside its own keys, so
// past every key the scene is as at the nearest key's time). `label` names the time, as the user
// gave it (e.g. "--time 7").
std::string outside_animation_warning(const Scene& scene, double time, std::string_view label);

// ---- Methods compared on one scene ------------------------------------------------------------

// A texturing method to try on a scene.
struct MethodVariant {
  std::string label;                 // "single", "transform-blend rigid", …
  Method method = Method::single;
  BlendMode blend = BlendMode::linear;
  bool fixed_support = false;        // hold texturing.support at the animation start (no keys, no follow)
};

// The scene textured by another method: a copy with texturing.method/blend changed (and the
// global support held when `fixed_support`). Throws InputError when the scene lacks what the
// method needs (e.g. no texturing.support for single or transform-blend).
Scene with_method(const Scene& scene, const MethodVariant& variant);

// The variants a side-by-side comparison shows: the scene's own method first, then single,
// color-blend, transform-blend linear and rigid, then the baselines projection and solid.
// When the global support moves (keys or follow), "single" keeps it and "single fixed" holds it,
// and the blend methods hold it too (their supports move with the primitives instead).
std::vector<MethodVariant> comparison_variants(const Scene& scene);

// ---- Sliding (DESIGN §2 "Quality measures") --------------------------------------------------

struct SlidingSettings {
  std::optional<int> resolution;  // polygonizer grid for the start points; unset: min(mesh.resolution, 64)
  int max_points = 1500;          // start points kept (an even stride through the candidates)
  int max_frames = 0;             // 0: every frame after the first; else at most this many, evenly spaced
                                  // (also the frames looked at for each primitive's first)
  double dominance = 0.99;        // α_i above which primitive i dominates a point
  Progress progress;
};

// Surface points where one primitive dominates, each primitive's from the first frame where it
// dominates any (a part that grows in, or comes apart from a blend, is sampled when it does).
struct SlidingSamples {
  std::vector<Vec3> points;      // on S at their frame's time
  std::vector<int> primitive;    // the dominant primitive of each
  std::vector<int> frame;        // the frame each was taken at (ascending): its reference
  int first_frame = -1;          // the earliest of those; -1: no frame has a dominated point
  double first_time = 0;
  std::vector<int> unsampled;    // primitives that dominate no point at any frame
};
// Polygonizes frame after frame until every primitive has dominated somewhere (or the frames run
// out); the first frame's points are thinned to settings.max_points by an even stride, later
// frames' newcomers by the same stride.
SlidingSamples sliding_samples(const Scene& scene, const SlidingSettings& settings);

struct SlidingMeasure {
  double mean = 0, p95 = 0, max = 0;  // texels of the layer's texture (u wrapped when periodic)
  long long samples = 0;               // (point, frame) pairs measured
  long long skipped = 0;               // color-blend: the dominant primitive had no particle there
  int points = 0, frames = 0;          // frames compared with the first
  int first_frame = -1;
  double first_time = 0;
  std::vector<std::pair<int, int>> reference_frames;  // (frame, points taken there), ascending
  std::vector<int> unsampled;          // SlidingSamples::unsampled
  TraceCounts counts;                  // particles traced over all frames
};

// Carries each sample with its primitive's motion M_i(t)·M_i(t0)⁻¹ from its own frame's time t0,
// projects it onto S(t), maps it by the scene's method (color-blend: the dominant primitive's
// layer) and measures how far its (u,v) moved from t0, in texels (the texture's scale and rotation
// applied), over the frames after t0. InputError when the scene has no animation.
SlidingMeasure measure_sliding(const Scene& scene, const SlidingSamples& samples, const SlidingSettings& settings);
SlidingMeasure measure_sliding(const Scene& scene, const SlidingSettings& settings);

// One row of a side-by-side table.
struct MethodReport {
  MethodVariant variant;
  bool available = true;
  std::string error;                  // why not, when unavailable
  SlidingMeasure sliding;
  std::optional<double> ghosting;     // at the ghosting time, over the whole mesh
};

// Sliding of every variant over the same start points (and ghosting at `ghosting_time` when set).
std::vector<MethodReport> compare_methods(const Scene& scene, std::span<const MethodVariant> variants,
                                          const SlidingSettings& settings,
                                          std::optional<double> ghosting_time = std::nullopt);

// ---- Image strips -------------------------------------------------------------------------------

struct MontageSettings {
  int columns = 0;                   // ≤ 0: all in one row
  int gap = 2;                       // pixels between tiles and around the edge
  Color background{1, 1, 1};
  Color caption_color{0.1f, 0.1f, 0.1f};
  int caption_scale = 1;             // pixel size of the built-in 5×7 font
};

// Tiles in rows of `columns`, each centred in its cell (as wide as the column's widest tile, as
// tall as the row's tallest), with its caption (when given and non-empty) centred below it. Captions use a built-in 5×7 font: letters (drawn
// as capitals), digits and - . , : / ( ) = + _ %.
Image montage(std::span<const Image> tiles, std::span<const std::string> captions = {},
              const MontageSettings& settings = {});

// Draws text with its top-left at (x, y); returns the width drawn.
int draw_text(Image& image, int x, int y, std::string_view text, const Color& color, int scale = 1);
int text_width(std::string_view text, int scale = 1);

// Box-filtered downscale / nearest upscale to width × height.
Image resize_image(const Image& image, int width, int height);

}  // namespace blobtex
