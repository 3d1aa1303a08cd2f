// load_scene / parse_scene: the top level of the scene file and the settings sections.
#include "scene/readers.hpp"

#include "blobtex/support.hpp"

#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

namespace blobtex {

namespace scene_detail {
namespace {

// Brackets the pre-scan allows: enough for a model of max_depth levels (ricci nodes take
// three brackets each) plus the transforms and vectors inside the deepest node.
constexpr int kMaxBracketDepth = 4 * SceneLimits::max_depth + 32;

struct Texturing {
  TexturingSettings settings;
  const json* support_json = nullptr;  // as written, for transform-blend's comparison
  std::optional<Value> follow;         // `follow`, checked against the model's names
  std::optional<Value> value;          // the section, for the checks that wait for the model
  std::string method = "single";       // as written
};

// The solid method divides coordinates (within SceneLimits::max_extent) by the support's own
// size into (u,v): as for a cylinder's height, at least its reciprocal keeps them finite as floats.
void check_solid_size(const Value& support, const SupportShape& shape) {
  const double size = SupportSurface(shape, Affine::Identity()).size();
  if (!(size >= 1 / SceneLimits::max_extent))
    support.fail("method \"solid\" divides coordinates by this support's size, " + format_number(size) +
                 ": it must be at least 1e-12");
}

Texturing read_texturing(const Value& value, const std::map<std::string, TextureSpec>& textures) {
  const Object o = value.object({"method", "blend", "support", "texture", "motion", "viscosity", "direction",
                                 "trace_field", "integrator", "crossing", "step", "tolerance", "max_steps", "max_length",
                                 "epsilon", "follow"});
  Texturing t;
  TexturingSettings& s = t.settings;
  if (auto v = o.find("method"))
    s.method = v->choice<Method>({{"single", Method::single},
                                  {"color-blend", Method::color_blend},
                                  {"transform-blend", Method::transform_blend},
                                  {"projection", Method::projection},
                                  {"solid", Method::solid}});
  if (auto v = o.find("blend")) s.blend = v->choice<BlendMode>({{"linear", BlendMode::linear}, {"rigid", BlendMode::rigid}});
  if (auto v = o.find("support")) {
    s.support = read_support(*v);
    t.support_json = &v->raw();
    if (s.method == Method::solid) check_solid_size(*v, s.support->shape);
  }
  if (auto v = o.find("texture")) s.texture = read_texture_name(*v, textures);
  if (auto v = o.find("motion"))
    s.motion = v->choice<MotionModel>(
        {{"kinematic", MotionModel::kinematic}, {"dynamic", MotionModel::dynamic}, {"electric", MotionModel::electric}});
  if (auto v = o.find("viscosity")) s.viscosity = v->non_negative();
  if (auto v = o.find("direction"))
    s.direction = v->choice<Direction>(
        {{"auto", Direction::automatic}, {"outward", Direction::outward}, {"inward", Direction::inward}});
  if (auto v = o.find("trace_field"))
    s.trace_field = v->choice<TraceField>({{"composite", TraceField::composite}, {"own", TraceField::own}});
  if (auto v = o.find("integrator"))
    s.integrator =
        v->choice<Integrator>({{"euler", Integrator::euler}, {"rk4", Integrator::rk4}, {"rk45", Integrator::rk45}});
  if (auto v = o.find("crossing"))
    s.crossing = v->choice<Crossing>({{"continuous", Crossing::continuous}, {"reintegrate", Crossing::reintegrate}});
  if (auto v = o.find("step")) s.step = v->positive();
  if (auto v = o.find("tolerance")) {
    // Below the doubles' own resolution of a position (~1e-16 relative) no step can meet it: steps
    // shrink to their floor and every particle runs out of them (1e-300 lost them all, 180× slower).
    s.tolerance = v->positive();
    if (s.tolerance < 1e-15) v->fail("must be at least 1e-15, got " + describe(v->raw()));
  }
  if (auto v = o.find("max_steps")) s.max_steps = static_cast<int>(v->integer(1, 100'000'000));
  if (auto v = o.find("max_length")) s.max_length = v->positive();
  if (auto v = o.find("follow")) {
    s.follow = v->string();
    t.follow = *v;
  }
  if (auto v = o.find("epsilon")) {
    const double e = v->number();
    if (!(e > 0 && e < 1)) v->fail("must be a number between 0 and 1 (exclusive), got " + describe(v->raw()));
    s.contribution_epsilon = e;
  }

  if (auto v = o.find("method")) t.method = v->string();
  t.value = value;
  return t;
}

constexpr std::string_view kColorBlend = R"("method": "color-blend")";

// single / projection / solid read everything from `texturing`; transform-blend shares these.
// Checked once the model is read, to say when its primitives carry supports of their own.
void check_texturing_sources(const Texturing& t, const Node& model) {
  const TexturingSettings& s = t.settings;
  if (s.method == Method::color_blend) return;
  if (!s.support) t.value->fail("method \"" + t.method + "\" needs a \"support\" here" + own_supports_note(model, kColorBlend));
  if (!s.texture) t.value->fail("method \"" + t.method + "\" needs a \"texture\" here" + own_supports_note(model, kColorBlend));
}

bool has_own_support(const Node& node) {
  if (node.support) return true;
  for (const Node& child : node.children)
    if (has_own_support(child)) return true;
  return false;
}

void node_names(const Node& node, std::vector<std::string_view>& out) {
  if (!node.name.empty()) out.push_back(node.name);
  for (const Node& child : node.children) node_names(child, out);
}

// The nodes of the tree named `name`, depth-first.
void nodes_named(const Node& node, const std::string& name, std::vector<const Node*>& out) {
  if (node.name == name) out.push_back(&node);
  for (const Node& child : node.children) nodes_named(child, name, out);
}

// `follow` must say which node: a copied limb whose name was kept would otherwise be followed
// or not by its place in the file.
void require_one_node_named(const Value& follow, const Node& model) {
  std::vector<const Node*> named;
  nodes_named(model, follow.string(), named);
  if (named.size() < 2) return;
  std::string where;
  for (const Node* n : named) where += (where.empty() ? "" : ", ") + n->pointer;
  follow.fail(std::to_string(named.size()) + " nodes are named " + describe(follow.raw()) + " (" + where +
              "): give the one to follow a name of its own");
}

// `follow` names no node: the closest name, as for texture names, else the names there are.
[[noreturn]] void no_such_node(const Value& follow, const Node& model) {
  std::vector<std::string_view> names;
  node_names(model, names);
  const std::string near = did_you_mean(follow.string(), names);
  std::string message = "no node is named " + describe(follow.raw());
  if (names.empty()) message += " (no node of the model has a \"name\")";
  else if (!near.empty()) message += near;
  else if (names.size() <= 8) message += " (named: " + quoted_list(names) + ")";
  follow.fail(message);
}

// A point within SceneLimits::max_extent of the origin (see check_extent).
Vec3 within_extent(const Value& value) {
  const Vec3 p = value.vec3();
  if (!(p.cwiseAbs().maxCoeff() <= SceneLimits::max_extent)) {
    std::ostringstream limit;
    limit << SceneLimits::max_extent;
    value.fail("must lie within " + limit.str() + " of the origin on every axis, got " + describe(value.raw()));
  }
  return p;
}

MeshSettings read_mesh(const Value& value) {
  const Object o = value.object({"resolution", "bounds", "refine", "creases"});
  MeshSettings m;
  if (auto v = o.find("resolution")) m.resolution = static_cast<int>(v->integer(1, SceneLimits::max_resolution));
  if (auto v = o.find("refine")) m.refine = static_cast<int>(v->integer(0, SceneLimits::max_refine));
  if (auto v = o.find("creases")) m.creases = v->boolean();
  if (auto v = o.find("bounds")) {
    const Object b = v->object({"min", "max"});
    Aabb box;
    box.min = within_extent(b.required("min"));
    box.max = within_extent(b.required("max"));
    for (int i = 0; i < 3; ++i)
      if (!(box.min[i] < box.max[i]))
        v->fail("\"min\" must be below \"max\" on every axis, got " + describe(b.find("min")->raw()) + " and " +
                describe(b.find("max")->raw()));
    m.bounds = box;
  }
  return m;
}

Camera read_camera(const Value& value) {
  const Object o = value.object({"eye", "target", "up", "fov"});
  Camera c;
  c.eye = within_extent(o.required("eye"));
  c.target = within_extent(o.required("target"));
  if (auto v = o.find("up")) c.up = v->direction();
  if (auto v = o.find("fov")) {
    c.fov = v->number();
    if (!(c.fov > 0 && c.fov < 180)) v->fail("must be an angle in degrees between 0 and 180 (exclusive), got " + describe(v->raw()));
  }
  const Vec3 view = c.target - c.eye;
  if (!(view.norm() > 1e-12)) o.fail("\"eye\" and \"target\" must differ");
  if (view.normalized().cross(c.up).norm() < 1e-9) o.fail("\"up\" must not be parallel to the view direction");
  return c;
}

ImageSettings read_image(const Value& value) {
  const Object o = value.object({"width", "height", "background", "samples", "shadows", "ambient", "specular", "shininess"});
  ImageSettings im;
  if (auto v = o.find("width")) im.width = static_cast<int>(v->integer(1, SceneLimits::max_image_side));
  if (auto v = o.find("height")) im.height = static_cast<int>(v->integer(1, SceneLimits::max_image_side));
  if (auto v = o.find("background")) im.background = v->color();
  if (auto v = o.find("samples")) im.samples = static_cast<int>(v->integer(1, 256));
  if (auto v = o.find("shadows")) im.shadows = v->boolean();
  if (auto v = o.find("ambient")) {
    im.ambient = v->non_negative();
    if (im.ambient > 1) v->fail("must be a number from 0 to 1, got " + describe(v->raw()));
  }
  if (auto v = o.find("specular")) im.specular = v->non_negative();
  if (auto v = o.find("shininess")) im.shininess = v->positive();
  const long long total = static_cast<long long>(im.width) * im.height * im.samples;
  if (total > SceneLimits::max_image_samples)
    o.fail("width × height × samples is " + std::to_string(total) + ", more than the limit of " +
           std::to_string(SceneLimits::max_image_samples));
  return im;
}

std::vector<Light> read_lights(const Value& value) {
  std::vector<Light> lights;
  for (const Value& item : value.elements()) {
    const Object o = item.object({"direction", "intensity", "color"});
    Light l;
    l.direction = o.required("direction").direction();
    if (auto v = o.find("intensity")) l.intensity = v->non_negative();
    if (auto v = o.find("color")) l.color = v->color();
    lights.push_back(l);
  }
  return lights;
}

AnimationSettings read_animation(const Value& value) {
  const Object o = value.object({"start", "end", "frames", "fps"});
  AnimationSettings a;
  if (auto v = o.find("start")) a.start = v->number();
  if (auto v = o.find("end")) a.end = v->number();
  if (auto v = o.find("frames")) a.frames = static_cast<int>(v->integer(1, SceneLimits::max_frames));
  if (auto v = o.find("fps")) {
    a.fps = v->positive();
    // Frame k is shown from k/fps (as a float in a .glb flipbook, and ffmpeg's -framerate): keep
    // those finite and distinct.
    if (!(a.fps >= 1e-3 && a.fps <= 1000)) v->fail("must be a frame rate from 0.001 to 1000, got " + describe(v->raw()));
  }
  if (a.end < a.start)
    (o.find("end") ? *o.find("end") : o.value()).fail("\"end\" must not be before \"start\"");
  if (!std::isfinite(a.end - a.start))
    (o.find("end") ? *o.find("end") : o.value())
        .fail("\"end\" − \"start\" must be a finite number, got " + format_number(a.end) + " − " + format_number(a.start));
  return a;
}

Scene read_scene(const Value& root, const std::filesystem::path& file) {
  const Object o = root.object(
      {"blobtex", "iso", "textures", "model", "texturing", "mesh", "camera", "image", "lights", "animation"});
  Scene scene;
  scene.file = file;
  {
    const Value v = o.required("blobtex");
    if (!v.is_number()) v.fail("must be the format version 1, got " + describe(v.raw()));
    if (v.raw().get<double>() != 1)
      v.fail("unsupported format version " + describe(v.raw()) + " (this blobtex reads version 1)");
    scene.version = 1;
  }
  if (auto v = o.find("iso")) scene.iso = v->positive();
  if (auto v = o.find("textures")) scene.textures = read_textures(*v);

  // Texturing first: the model's cross-checks depend on its method.
  Texturing texturing;
  if (auto v = o.find("texturing")) texturing = read_texturing(*v, scene.textures);
  scene.texturing = texturing.settings;

  ModelContext context;
  context.textures = &scene.textures;
  context.method = scene.texturing.method;
  context.common_support = texturing.support_json;
  context.common_texture = scene.texturing.texture;
  scene.model = read_model(o.required("model"), context);
  if (texturing.value) check_texturing_sources(texturing, scene.model);
  if (texturing.follow) {
    if (scene.texturing.method == Method::color_blend || scene.texturing.method == Method::transform_blend)
      texturing.follow->fail("only a global support (single, projection, solid) can follow a node");
    if (!find_node(scene.model, *scene.texturing.follow)) no_such_node(*texturing.follow, scene.model);
    require_one_node_named(*texturing.follow, scene.model);
  }

  check_extent(scene, root);

  if (auto v = o.find("mesh")) scene.mesh = read_mesh(*v);
  if (auto v = o.find("camera")) scene.camera = read_camera(*v);
  if (auto v = o.find("image")) scene.image = read_image(*v);
  if (auto v = o.find("lights")) scene.lights = read_lights(*v);
  if (auto v = o.find("animation")) scene.animation = read_animation(*v);
  return scene;
}

}  // namespace
}  // namespace scene_detail

std::string own_supports_note(const Node& model, std::string_view meant) {
  return scene_detail::has_own_support(model)
             ? " (the primitives carry their own supports: did you mean " + std::string(meant) + "?)"
             : "";
}

Scene parse_scene(std::string_view text, const std::filesystem::path& file) {
  using namespace scene_detail;
  const Source source{file.string(), file.parent_path()};
  const json document = parse_document(text, source, kMaxBracketDepth);
  return read_scene(Value(source, document, ""), file);
}

Scene load_scene(const std::filesystem::path& file) {
  std::error_code ec;
  if (std::filesystem::is_directory(file, ec)) throw InputError(file.string() + ": is a directory, not a scene file");
  // A device or a pipe could be read forever (/dev/zero) or block (a FIFO with no writer).
  if (std::filesystem::exists(file, ec) && !std::filesystem::is_regular_file(file, ec))
    throw InputError(file.string() + ": not a regular file");
  if (const auto size = std::filesystem::file_size(file, ec); !ec && size > SceneLimits::max_scene_bytes)
    throw InputError(file.string() + ": " + std::to_string(size) + " bytes: a scene file may have at most " +
                     std::to_string(SceneLimits::max_scene_bytes));
  std::ifstream in(file, std::ios::binary);
  if (!in) throw InputError(file.string() + ": cannot open: " + std::strerror(errno));
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw InputError(file.string() + ": cannot read: " + std::strerror(errno));
  return parse_scene(text.str(), file);
}

}  // namespace blobtex
