// The scene file (DESIGN §3): loading, validation, and the settings every stage reads.
#pragma once

#include "blobtex/common.hpp"
#include "blobtex/model.hpp"
#include "blobtex/support.hpp"
#include "blobtex/texture.hpp"

#include <cmath>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace blobtex {

enum class Method { single, color_blend, transform_blend, projection, solid };
enum class BlendMode { linear, rigid };
enum class MotionModel { kinematic, dynamic, electric };
enum class Direction { automatic, outward, inward };
enum class TraceField { composite, own };
enum class Integrator { euler, rk4, rk45 };
// How a particle finds where it crossed T. continuous: rk45 searches the step's continuous
// extension (no field evaluations) and a flat stride its line, by Illinois. reintegrate: DESIGN
// §2's halving of the step, re-integrating from its start (of the line, on a stride). Euler and
// rk4 always re-integrate their integrated steps.
enum class Crossing { continuous, reintegrate };

// `texturing`: how texture coordinates are computed (DESIGN §2, paper §3–5).
struct TexturingSettings {
  Method method = Method::single;
  BlendMode blend = BlendMode::linear;
  std::optional<SupportSpec> support;   // world space (single/projection/solid); canonical (transform-blend)
  std::optional<std::string> texture;   // name in Scene::textures
  MotionModel motion = MotionModel::kinematic;
  double viscosity = 1;                 // γ of the dynamic model
  Direction direction = Direction::automatic;
  std::optional<TraceField> trace_field;  // unset: own for color-blend, composite otherwise
  Integrator integrator = Integrator::rk45;
  Crossing crossing = Crossing::continuous;
  double step = 0.01;                   // integration step (scene units); rk45's first step
  double tolerance = 1e-7;              // relative to scene size: rk45 error and |g_T| at the crossing
  int max_steps = 20000;
  std::optional<double> max_length;     // path length limit; unset: 10 × scene size
  double contribution_epsilon = 1e-3;   // color-blend: primitives with α_i ≤ ε get no particle
  std::optional<std::string> follow;    // the global support is carried by this node's transform

  TraceField effective_trace_field() const {
    if (trace_field) return *trace_field;
    return method == Method::color_blend ? TraceField::own : TraceField::composite;
  }
};

// `mesh`: the polygonizer's grid.
struct MeshSettings {
  int resolution = 128;           // cells along the longest side of the bounds
  std::optional<Aabb> bounds;     // unset: from the primitives' supports
  int refine = 4;                 // fault refinement levels (FaultRefinement::levels); 0: off
  bool creases = true;            // split edges at the sharp creases of union/intersection/difference
};

// `camera`: perspective, vertical field of view in degrees.
struct Camera {
  Vec3 eye{0, -6, 2};
  Vec3 target = Vec3::Zero();
  Vec3 up = Vec3::UnitZ();
  double fov = 40;
};

// `image`: output size and shading.
struct ImageSettings {
  int width = 800, height = 600;
  Color background{0x1e / 255.0f, 0x1e / 255.0f, 0x1e / 255.0f};
  int samples = 4;           // samples per pixel (supersampling / jittered rays)
  bool shadows = true;       // ray tracer: shadow rays
  double ambient = 0.2;      // ambient light level
  double specular = 0.0;     // Blinn-Phong strength (0: Lambert only)
  double shininess = 32;     // Blinn-Phong exponent
};

// A directional light; `direction` is the way the light travels.
struct Light {
  Vec3 direction{-1, 1, -2};
  double intensity = 0.9;
  Color color{1, 1, 1};
};

// `animation`: the frames `animate` renders, times start…end inclusive.
struct AnimationSettings {
  double start = 0, end = 1;
  int frames = 48;
  double fps = 24;
  double time_of_frame(int i) const {
    return frames <= 1 ? start : std::lerp(start, end, static_cast<double>(i) / (frames - 1));  // no inf·0
  }
};

// A whole scene, validated.
struct Scene {
  std::filesystem::path file;       // where it was read from (for messages and relative paths)
  int version = 1;
  double iso = 0.5;
  std::map<std::string, TextureSpec> textures;
  Node model;
  TexturingSettings texturing;
  MeshSettings mesh;
  std::optional<Camera> camera;     // unset: framed automatically from the bounds
  ImageSettings image;
  std::vector<Light> lights;        // empty in the file: one default light
  std::optional<AnimationSettings> animation;
};

// Limits that bad input is checked against up front (so we refuse instead of dying).
struct SceneLimits {
  static constexpr int max_resolution = 4096;      // mesh.resolution
  static constexpr int max_refine = 8;             // mesh.refine
  static constexpr int max_image_side = 16384;     // image.width/height
  static constexpr long long max_image_samples = 1LL << 30;  // width·height·samples
  static constexpr int max_depth = 256;            // nesting of the model tree
  static constexpr int max_frames = 100000;
  static constexpr int max_texture_side = 16384;   // decoded image files
  static constexpr double max_extent = 1e12;       // distance from the origin of any coordinate
  static constexpr long long max_scene_bytes = 256LL << 20;  // a scene file
};

// Reads and validates a scene file; throws InputError "file: /pointer: message".
Scene load_scene(const std::filesystem::path& file);
// The same from text; `file` names it in messages and anchors relative paths.
Scene parse_scene(std::string_view text, const std::filesystem::path& file);

// " (the primitives carry their own supports: did you mean <meant>?)" when a node of `model` has a
// support of its own, else "": for messages of a method that finds no support (`meant`:
// "method": "color-blend" or, without a texturing section, the section with it).
std::string own_supports_note(const Node& model, std::string_view meant);

}  // namespace blobtex
