// `blobtex animate` (frames and video) and the sliding table of `blobtex stats --sliding`.
#include "commands.hpp"

#include "progress.hpp"

#include "blobtex/animation.hpp"
#include "blobtex/output.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cstdio>
#include <iostream>

namespace blobtex::cli {
namespace fs = std::filesystem;

namespace {

long long parse_int(std::string_view text, const std::string& what) {
  long long value = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (ec != std::errc() || end != text.data() + text.size())
    throw InputError("--frames: '" + what + "': expected A:B with integer frame indices");
  return value;
}

// "A:B" (half-open), "A:" (to the end), ":B", or "A" (one frame); unset: all. Every form is
// checked here, so that any range the user typed is refused in one shape, naming it.
std::pair<int, int> parse_frames(const std::optional<std::string>& given, const Scene& scene, int frames) {
  if (!given) return {0, frames};
  const std::string& text = *given;
  const std::string within = "the animation's 0:" + std::to_string(frames) + " (frames 0 … " +
                             std::to_string(frames - 1) + ")";
  if (text.empty())
    throw InputError(scene.file.string() + ": --frames '': names no frames; give A:B (half-open), A:, :B or A within " +
                     within);
  const auto colon = text.find(':');
  const std::string a = text.substr(0, colon), b = colon == std::string::npos ? "" : text.substr(colon + 1);
  const long long first = a.empty() ? 0 : parse_int(a, text);
  // A lone index is [A, A + 1), held below frames + 1 so that a huge A cannot overflow.
  const long long last = colon == std::string::npos ? std::min<long long>(first, frames) + 1
                         : b.empty()                 ? frames
                                                     : parse_int(b, text);
  if (first < 0 || last > frames || first >= last)
    throw InputError(scene.file.string() + ": --frames " + text + ": not a non-empty range within " + within);
  return {static_cast<int>(first), static_cast<int>(last)};
}

// What the user may have meant by a frames' folder named like a file (-o x.mp4 and the like).
std::string instead_of_file_name(const Options& o) {
  std::string ext = fs::path(o.output).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  const std::string folder = fs::path(o.output).replace_extension().string();
  const std::string_view kind = file_kind(o.output);
  if (kind == "a video") return "for a video, use -o " + folder + " --video " + o.output;
  if (kind == "an image")
    return "the frames go to " + folder + "/frame_0000.png …: use -o " + folder + " (one still: render --time T -o " +
           o.output + ")";
  const std::string flipbook = ext == ".glb" ? o.output + " without --meshes" : folder + ".glb";
  const std::string format = ext == ".ply" || ext == ".obj" ? ext.substr(1) : "glb";
  return "for one animated mesh (a flipbook), use -o " + flipbook + "; for a mesh file a frame, -o " + folder +
         " --meshes " + format;
}

// The frames' folder, before any work: one named like a file is a file meant (say which
// option writes it), and one with nowhere to go is refused (check_frames_folder).
void check_frames_output(const Options& o) {
  if (const std::string_view kind = file_kind(o.output); !kind.empty())
    throw InputError("-o " + o.output + ": animate writes its frames into a folder, and this is named like " +
                     std::string(kind) + " file; " + instead_of_file_name(o));
  check_frames_folder(o.output);
}

// ", in frames 12 (40), 13 (31)" (", most in frames …" when more lost some): where an animation
// of more than one frame lost particles, so that the user knows which frames to look at.
std::string lost_frames_note(std::span<const TraceCounts> frames, int first) {
  if (frames.size() < 2) return {};
  const auto most = frames_losing_most(frames, first);
  if (most.empty()) return {};
  const auto losing = std::count_if(frames.begin(), frames.end(), [](const TraceCounts& c) { return c.lost > 0; });
  std::string note = std::string(losing > static_cast<long>(most.size()) ? ", most" : ",") + " in frame" +
                     (most.size() > 1 ? "s" : "");
  for (std::size_t i = 0; i < most.size(); ++i)
    note += (i ? ", " : " ") + std::to_string(most[i].first) + " (" + std::to_string(most[i].second) + ")";
  return note;
}

void check_video(const std::string& video) {
  if (video.empty()) return;
  std::string ext = fs::path(video).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext != ".mp4" && ext != ".gif")
    throw InputError("--video " + video + ": unknown video format '" + ext + "' (use .mp4 or .gif)");
  check_destination(video);
  if (!find_ffmpeg())  // before rendering, so no one waits for frames that cannot become a video
    throw RunError("--video: ffmpeg not found on PATH (scripts/setup.sh installs Debian's ffmpeg); nothing rendered");
}



// `animate -o FILE.glb`: the frames' textured meshes in one animated .glb.
int run_flipbook(const Options& o) {
  const char* image_only = !o.video.empty() ? "--video" : o.renderer_given ? "--renderer"
                           : o.width ? "--width" : o.height ? "--height" : nullptr;
  if (image_only)
    throw InputError(std::string(image_only) + ": -o " + o.output + " writes an animated mesh, not images");
  const Scene scene = load_scene_for(o);
  const AnimationSettings anim = animation_of(scene);
  const auto [first, last] = parse_frames(o.frames, scene, anim.frames);
  ProgressBar bar("animate", o.quiet);
  MeshAnimationSettings s;
  s.first = first;
  s.last = last;
  s.resolution = o.resolution;
  if (o.atlas) s.atlas.max_side = *o.atlas;
  s.y_up = o.y_up;
  s.quantize = o.quantize;
  s.progress = bar.callback();
  const MeshAnimationFile f = export_mesh_animation(scene, o.output, s);
  bar.done();
  warn(f.surface_warning);
  warn_lost(scene, f.counts, f.lost_hint, lost_frames_note(f.frame_counts, first));
  if (!o.quiet)
    std::cerr << "blobtex: wrote " << o.output << ": frames " << first << ".." << last - 1 << " (" << f.frames
              << (f.frames == 1 ? " frame, " : " frames, ") << f.triangles << " triangles, " << f.images << (f.images == 1 ? " image, " : " images, ")
              << f.duration << " s at " << anim.fps << " fps; " << f.seconds / f.frames << " s per frame)\n";
  return 0;
}

}  // namespace

int run_animate(const Options& o) {
  if (o.meshes.empty() && is_glb(o.output)) return run_flipbook(o);
  if (o.atlas && o.meshes.empty())
    throw InputError("--atlas: needs --meshes glb|obj or -o FILE.glb (a baked atlas belongs to a mesh)");
  if (o.y_up && o.meshes.empty())
    throw InputError("--y-up: needs --meshes glb|ply|obj or -o FILE.glb (it turns exported meshes)");
  if (o.quantize && o.meshes != "glb")
    throw InputError("--quantize: needs --meshes glb or -o FILE.glb (only glTF holds quantized meshes)");
  check_frames_output(o);
  const Scene scene = load_scene_for(o);
  const bool meshes = !o.meshes.empty();  // an untextured mesh sequence is still a mesh sequence
  if (!meshes) require_texturing(scene);
  const AnimationSettings anim = animation_of(scene);
  const auto [first, last] = parse_frames(o.frames, scene, anim.frames);
  check_video(o.video);
  ProgressBar bar("animate", o.quiet);
  FrameSettings s;
  s.first = first;
  s.last = last;
  s.renderer = o.renderer == "ray" ? Renderer::ray : Renderer::raster;
  s.width = o.width;
  s.height = o.height;
  s.resolution = o.resolution;
  if (meshes) s.mesh_format = "." + o.meshes;
  if (o.atlas) s.mesh_export.atlas.max_side = *o.atlas;
  s.mesh_export.y_up = o.y_up;
  s.mesh_export.quantize = o.quantize;
  s.output_dir = o.output;
  s.progress = bar.callback();
  const FramesResult r = render_frames(scene, s);
  bar.done();
  warn(r.surface_warning);
  warn_lost(scene, r.counts, r.lost_hint, lost_frames_note(r.frame_counts, first));
  if (!o.quiet)
    std::cerr << "blobtex: wrote " << (meshes ? "the meshes of frames " : "frames ") << first << ".." << last - 1
              << " to " << o.output << " ("
              << r.seconds / (last - first) << " s per frame)\n";
  if (!o.video.empty()) {
    assemble_video(o.output, first, last - first, anim.fps, o.video, scene.image.background);
    if (!o.quiet) std::cerr << "blobtex: wrote " << o.video << "\n";
  }
  return 0;
}

// The frames `stats --sliding` compares at most, evenly spaced: a long animation is measured in
// seconds, not hours (100 000 frames took minutes a method).
constexpr int kSlidingFrames = 240;

nlohmann::json sliding_json(const Scene& scene, const Options& o, double time) {
  ProgressBar bar("sliding", o.quiet);
  SlidingSettings s;
  s.resolution = o.resolution;
  s.max_frames = kSlidingFrames;
  s.progress = bar.callback();
  const std::vector<MethodVariant> variants = comparison_variants(scene);
  const std::vector<MethodReport> reports = compare_methods(scene, variants, s, time);
  bar.done();
  nlohmann::json methods = nlohmann::json::array();
  nlohmann::json j;
  for (const MethodReport& r : reports) {
    nlohmann::json m = {{"label", r.variant.label}, {"available", r.available}};
    if (!r.available) {
      m["error"] = r.error;
      methods.push_back(m);
      continue;
    }
    const SlidingMeasure& x = r.sliding;
    m.update({{"mean", x.mean}, {"p95", x.p95}, {"max", x.max}, {"samples", x.samples},
              {"skipped", x.skipped}, {"lost", x.counts.lost}});
    if (r.ghosting) m["ghosting"] = *r.ghosting;
    methods.push_back(m);
    j["first_frame"] = x.first_frame;
    j["first_time"] = x.first_time;
    j["points"] = x.points;
    j["frames"] = x.frames;
    j["reference_frames"] = nlohmann::json::array();
    for (const auto& [frame, points] : x.reference_frames)
      j["reference_frames"].push_back({{"frame", frame}, {"points", points}});
    j["unsampled"] = nlohmann::json::array();
    const std::vector<const Node*> nodes = primitives_depth_first(scene.model);
    for (int i : x.unsampled) {
      const Node& n = *nodes.at(static_cast<std::size_t>(i));
      j["unsampled"].push_back({{"primitive", i}, {"name", n.name}, {"pointer", n.pointer}});
    }
  }
  j["units"] = "texels";
  j["animation_frames"] = scene.animation ? scene.animation->frames : 0;
  j["max_frames"] = kSlidingFrames;
  j["ghosting_time"] = time;
  j["methods"] = methods;
  return j;
}

// "1400 from frame 0, 100 from frame 7": where the sliding's points were taken.
std::string reference_frames_text(const nlohmann::json& j) {
  std::string out;
  for (const auto& r : j.value("reference_frames", nlohmann::json::array()))
    out += (out.empty() ? "" : ", ") + std::to_string(r["points"].get<int>()) + " from frame " +
           std::to_string(r["frame"].get<int>());
  return out.empty() ? "none" : out;
}

void print_sliding(const nlohmann::json& j) {
  const bool thinned = j.value("animation_frames", 0) > j.value("max_frames", 0) + 1;
  std::printf("sliding (texels; points dominated by one primitive: %s, each against the frames after it%s; "
              "ghosting at t = %g)\n",
              reference_frames_text(j).c_str(),
              thinned ? (" (at most " + std::to_string(j["max_frames"].get<int>()) + ", evenly spaced)").c_str() : "",
              j["ghosting_time"].get<double>());
  for (const auto& u : j.value("unsampled", nlohmann::json::array())) {
    const std::string name = u["name"].get<std::string>();
    std::printf("  not measured: %s (%s) dominates no point (α > 0.99) at any frame\n",
                name.empty() ? ("primitive " + std::to_string(u["primitive"].get<int>())).c_str()
                             : ("'" + name + "'").c_str(),
                u["pointer"].get<std::string>().c_str());
  }
  std::printf("  %-26s %10s %10s %10s %10s\n", "method", "mean", "p95", "max", "ghosting");
  for (const auto& m : j["methods"]) {
    const std::string label = m["label"].get<std::string>();
    if (!m["available"].get<bool>()) {
      std::printf("  %-26s unavailable: %s\n", label.c_str(), m["error"].get<std::string>().c_str());
      continue;
    }
    std::printf("  %-26s %10.4g %10.4g %10.4g %10.4g\n", label.c_str(), m["mean"].get<double>(),
                m["p95"].get<double>(), m["max"].get<double>(), m.value("ghosting", 0.0));
  }
}

}  // namespace blobtex::cli
