// The parts of the scene loader, one per concept (private).
#pragma once

#include "blobtex/scene.hpp"
#include "scene/json_reader.hpp"

#include <map>
#include <optional>
#include <string>

namespace blobtex::scene_detail {

// `transform` / `keys` of a node or support object (one or the other). With `weights` (a
// primitive's), a key may also give a `weight` (≥ 0): one entry per key, empty where it gives none.
AnimatedTransform read_placement(const Object& owner, std::vector<std::optional<double>>* weights = nullptr);
// A transform object; `keyframe`: a key of `keys` (then `time` is read into *time, `matrix` refused;
// `weighted`: it may hold a `weight`, left to read_placement).
TransformSpec read_transform(const Value& value, bool keyframe = false, double* time = nullptr, bool weighted = false);
// `{"sphere" | "cylinder" | "plane": {…}, "transform"?, "keys"?}`.
SupportSpec read_support(const Value& value);

// The `textures` map; image files are checked (exist, decode, size) here.
std::map<std::string, TextureSpec> read_textures(const Value& value);
// A texture name that must be defined in `textures`.
std::string read_texture_name(const Value& value, const std::map<std::string, TextureSpec>& textures);

// What the model reader needs to know of the rest of the scene for its cross-checks.
struct ModelContext {
  const std::map<std::string, TextureSpec>* textures = nullptr;
  Method method = Method::single;
  const json* common_support = nullptr;        // texturing.support as written, when given
  std::optional<std::string> common_texture;   // texturing.texture
};
Node read_model(const Value& value, const ModelContext& context);

// Refuses a model or support that reaches beyond SceneLimits::max_extent (`root`: the document).
void check_extent(const Scene& scene, const Value& root);

}  // namespace blobtex::scene_detail
