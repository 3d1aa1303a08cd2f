// What the animation commands check before any frame: the frames' folder, times outside the
// animation; and which frames lost particles.
#include "blobtex/animation.hpp"
#include "common/text.hpp"

#include <algorithm>
#include <array>

namespace blobtex {
namespace fs = std::filesystem;

namespace {

using detail::lower_extension;
using detail::short_number;

// Widens `span` to the first and last key times of `keys` (any type with a `time`).
template <class Keys>
void widen(std::optional<std::pair<double, double>>& span, const Keys& keys) {
  if (keys.empty()) return;
  const double a = keys.front().time, b = keys.back().time;
  span = span ? std::pair{std::min(span->first, a), std::max(span->second, b)} : std::pair{a, b};
}

void widen_by_node(std::optional<std::pair<double, double>>& span, const Node& node) {
  widen(span, node.transform.keys);
  if (node.support) widen(span, node.support->transform.keys);
  for (const Node& child : node.children) widen_by_node(span, child);
}

}  // namespace

std::string_view file_kind(const fs::path& path) {
  static const std::array<std::pair<std::string_view, std::string_view>, 16> kinds{{
      {".png", "an image"}, {".jpg", "an image"}, {".jpeg", "an image"},
      {".mp4", "a video"}, {".gif", "a video"}, {".webm", "a video"}, {".mov", "a video"}, {".mkv", "a video"},
      {".avi", "a video"}, {".glb", "a mesh"}, {".gltf", "a mesh"}, {".obj", "a mesh"}, {".ply", "a mesh"},
      {".mtl", "a mesh"}, {".stl", "a mesh"}, {".fbx", "a mesh"}}};
  const std::string ext = lower_extension(path);
  for (const auto& [e, kind] : kinds)
    if (e == ext) return kind;
  return {};
}

void check_frames_folder(const fs::path& dir) {
  const std::string name = dir.string();
  if (dir.empty()) throw InputError("the frames' folder has no name");
  if (const std::string_view kind = file_kind(dir); !kind.empty())
    throw InputError(name + ": cannot write the frames: the folder is named like " + std::string(kind) +
                     " file (name it without " + dir.extension().string() + ")");
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_directory(dir, ec))
    throw InputError(name + ": cannot write the frames: it exists and is not a folder");
  // The folder is made with its missing parents: the nearest one there must be a folder.
  fs::path up = dir;
  while (!fs::exists(up, ec) && up.has_parent_path() && up.parent_path() != up) up = up.parent_path();
  if (fs::exists(up, ec) && !fs::is_directory(up, ec))
    throw InputError(name + ": cannot write the frames: " + up.string() + " is not a folder");
}

std::vector<std::pair<int, long long>> frames_losing_most(std::span<const TraceCounts> frames, int first, int count) {
  std::vector<std::pair<int, long long>> out;
  for (std::size_t k = 0; k < frames.size(); ++k)
    if (frames[k].lost > 0) out.emplace_back(first + static_cast<int>(k), frames[k].lost);
  std::stable_sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.second > b.second; });
  if (static_cast<int>(out.size()) > count) out.resize(std::max(count, 0));
  return out;
}

std::optional<std::pair<double, double>> key_span(const Scene& scene) {
  std::optional<std::pair<double, double>> span;
  widen_by_node(span, scene.model);
  if (scene.texturing.support) widen(span, scene.texturing.support->transform.keys);
  for (const auto& [name, texture] : scene.textures) widen(span, texture.keys);
  return span;
}

std::string outside_animation_warning(const Scene& scene, double time, std::string_view label) {
  if (!scene.animation) return {};
  const AnimationSettings& a = *scene.animation;
  const auto span = key_span(scene);
  if (!span || (time >= a.start && time <= a.end)) return {};  // unkeyed: the same at any time
  const bool after = time > a.end;
  const double edge = after ? span->second : span->first;  // the last (first) key of all
  std::string text = scene.file.string() + ": " + std::string(label) + " is outside the animation (" +
                     short_number(a.start) + " … " + short_number(a.end) + "); ";
  if (after ? time >= edge : time <= edge)
    return text + "keys hold their " + (after ? "last" : "first") + " values there, so the scene is as at t = " +
           short_number(edge);
  return text + "its keys " + (after ? "run on to" : "start at") + " t = " + short_number(edge) +
         ", so the scene still changes there";
}

}  // namespace blobtex
