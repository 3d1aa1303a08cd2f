// Warnings: things the user should hear about though nothing failed (an empty or cut surface,
// a texture that cannot wrap its support, keys that turn the short way round).
#include "blobtex/pipeline.hpp"
#include "blobtex/texturing.hpp"
#include "common/hash.hpp"
#include "common/text.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <optional>
#include <sstream>
#include <utility>

namespace blobtex {

namespace {

using detail::short_number;

// The field stays below iso wherever the polygonizer looked: inside the scene's bounds when it
// gives them, else inside the primitives' own (outside which the field is 0).
std::string empty_surface(const Scene& scene, double time, bool within_bounds) {
  const std::string where = within_bounds ? "inside the mesh bounds (/iso, /mesh/bounds)"
                                          : "at any point of the mesh grid (/iso)";
  return scene.file.string() + ": the surface is empty at t = " + short_number(time) + ": the field does not reach iso " +
         short_number(scene.iso) + " " + where;
}

// False when every directed edge a → b has a twin b → a, as on a closed, consistently oriented
// mesh: then the sums of a non-symmetric hash over the edges both ways agree. One pass with no
// memory (~1 ns an edge), so that the edge count (a sort of every edge) runs only for a mesh
// that may be open. On both cores: sums modulo 2^64 do not depend on the split (3 ms of a
// 256³ export of bench_blobs_64 ran on one core while the other waited).
bool maybe_open(const TriangleMesh& m) {
  using Sums = std::pair<std::uint64_t, std::uint64_t>;  // forward, backward
  const Sums sums = tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, m.triangles.size(), 1 << 14), Sums{0, 0},
      [&](const tbb::blocked_range<std::size_t>& r, Sums s) {
        for (std::size_t i = r.begin(); i != r.end(); ++i)
          for (int k = 0; k < 3; ++k) {
            const Eigen::Vector3i& t = m.triangles[i];
            const auto a = static_cast<std::uint32_t>(t[k]), b = static_cast<std::uint32_t>(t[(k + 1) % 3]);
            s.first += detail::mix64((std::uint64_t(a) << 32) | b);
            s.second += detail::mix64((std::uint64_t(b) << 32) | a);
          }
        return s;
      },
      [](Sums x, const Sums& y) { return Sums{x.first + y.first, x.second + y.second}; });
  return sums.first != sums.second;
}

// A support and a texture that is put on it, with where the support is written.
struct Wrapped {
  const SupportShape* shape;
  std::string pointer;
  std::string texture;
};

std::vector<Wrapped> wrapped_textures(const Scene& scene) {
  std::vector<Wrapped> out;
  const TexturingSettings& t = scene.texturing;
  if (t.method == Method::solid) return out;  // no (u, v): the texture is extruded
  if (t.method != Method::color_blend) {
    if (t.support && t.texture) out.push_back({&t.support->shape, "/texturing/support", *t.texture});
    return out;
  }
  for (const PrimitiveSupport& p : primitive_supports(scene, scene.animation ? scene.animation->start : 0.0)) {
    const bool seen = std::any_of(out.begin(), out.end(), [&](const Wrapped& w) {
      return w.pointer == p.pointer && w.texture == p.texture;
    });
    if (!seen) out.push_back({&p.support->shape, p.pointer, p.texture});
  }
  return out;
}

// The times at which a keyed placement is checked: each key, and a quarter, half and three
// quarters of the way to the next.
std::vector<double> placement_times(const TextureSpec& spec) {
  std::vector<double> out;
  for (std::size_t k = 0; k < spec.keys.size(); ++k) {
    out.push_back(spec.keys[k].time);
    if (k + 1 < spec.keys.size())
      for (double f : {0.25, 0.5, 0.75}) out.push_back(spec.keys[k].time + f * (spec.keys[k + 1].time - spec.keys[k].time));
  }
  return out;
}

// The texture's own period along texture axis c: 1 under repeat (2 under mirror), or for a
// checker of an even number of cells along c under repeat, two cells (a shift by two cells shows
// the same checker).
double pattern_period(const TextureSpec& spec, int c) {
  if (spec.wrap[c] == Wrap::mirror) return 2;
  if (const auto* checker = std::get_if<CheckerPattern>(&spec.pattern)) {
    const int cells = c == 0 ? checker->cells_u : checker->cells_v;
    if (cells % 2 == 0) return 2.0 / cells;
  }
  return 1;
}

// How far the placement moves the texture across a seam whose step in (u, v) is `step`.
Vec2 seam_step(const TextureSpec& placed, const Vec2& step) {
  const UvPlacement p(placed);
  return p(step) - p(Vec2::Zero());
}

// Whether a step across the seam shows as a jump: not whole periods of the pattern along an axis
// where it repeats (where it ends, the seam is read opposite the texture: Texture::nearest_copy).
bool jumps(const TextureSpec& placed, const Vec2& step) {
  for (int c = 0; c < 2; ++c) {
    if (!repeats(placed.wrap[c])) continue;
    const double periods = step[c] / pattern_period(placed, c);
    if (std::abs(periods - std::round(periods)) > 1e-6) return true;
  }
  return false;
}

std::string seam_message(const Scene& scene, const Wrapped& w, const TextureSpec& placed, std::optional<double> time,
                         bool v_seam, const Vec2& jump) {
  const bool turned = std::abs(std::remainder(placed.rotation_degrees, 90.0)) > 1e-9;
  std::string m = scene.file.string() + ": /textures/" + w.texture + " on the support at " + w.pointer + ": its placement" +
                  (time ? " at t = " + short_number(*time) : "") + " moves the texture by (" + short_number(jump.x()) + ", " +
                  short_number(jump.y()) + ") across the support's " + (v_seam ? "v" : "u") + " seam, not whole " +
                  (placed.wrap.any(Wrap::mirror) ? "pairs of periods (mirror)" : "periods") +
                  ", so the texture jumps there; ";
  if (turned)
    return m + "a rotation other than a multiple of 90° never wraps (it turns the seam's step into the other axis)";
  return m + "use a whole-number scale along " + (v_seam ? "v" : "u") + (placed.wrap.any(Wrap::mirror) ? " (even, under mirror)" : "");
}

std::string step_change_message(const Scene& scene, const Wrapped& w, double t0, const Vec2& s0, double t1,
                                const Vec2& s1, bool v_seam) {
  const auto pair = [](const Vec2& s) { return "(" + short_number(s.x()) + ", " + short_number(s.y()) + ")"; };
  return scene.file.string() + ": /textures/" + w.texture + " on the support at " + w.pointer +
         ": its placement moves the texture across the support's " + (v_seam ? "v" : "u") + " seam by " + pair(s0) +
         " at t = " + short_number(t0) + " and " + pair(s1) + " at t = " + short_number(t1) +
         ", whole periods at both but fractions in between, so the texture jumps along the seam while its keys " +
         "change it; keep the step the same from key to key (the scale along " + (v_seam ? "v" : "u") +
         ", and the rotation but for whole turns)";
}

// One warning for each pair of keys of `transform` (written at `pointer`/keys) that slerp turns
// the short way round.
void long_turns(const Scene& scene, const AnimatedTransform& transform, const std::string& pointer,
                std::vector<std::string>& out) {
  for (std::size_t k = 0; k + 1 < transform.keys.size(); ++k) {
    const Eigen::Quaterniond& a = transform.keys[k].transform.rotation;
    const Eigen::Quaterniond& b = transform.keys[k + 1].transform.rotation;
    if (a.dot(b) > 1e-9) continue;  // 180° exactly: either way round, which slerp picks by rounding
    const double degrees = a.angularDistance(b) * 180 / std::numbers::pi;
    out.push_back(scene.file.string() + ": " + pointer + "/keys/" + std::to_string(k) + " to " + pointer + "/keys/" +
                  std::to_string(k + 1) + ": the rotations are 180° or more apart as written; keys turn by the " +
                  "shorter arc (" + (degrees < 1e-6 ? std::string("no turn at all") : short_number(degrees) + "°") +
                  "), so put keys less than 180° apart along the turn you mean");
  }
}

void long_turns(const Scene& scene, const Node& node, std::vector<std::string>& out) {
  long_turns(scene, node.transform, node.pointer, out);
  if (node.support) long_turns(scene, node.support->transform, node.pointer + "/support", out);
  for (const Node& child : node.children) long_turns(scene, child, out);
}

}  // namespace

std::vector<std::string> keyframe_warnings(const Scene& scene) {
  std::vector<std::string> out;
  long_turns(scene, scene.model, out);
  if (scene.texturing.support) long_turns(scene, scene.texturing.support->transform, "/texturing/support", out);
  return out;
}

std::vector<std::string> texture_alpha_warnings(const Scene& scene) {
  std::vector<std::string> out;
  for (const std::string& name : used_texture_names(scene)) {
    const auto it = scene.textures.find(name);
    if (it == scene.textures.end() || it->second.matte()) continue;
    if (const auto* image = std::get_if<ImagePattern>(&it->second.pattern); image && image->alpha)
      out.push_back(scene.file.string() + ": /textures/" + name + ": " + image->path.string() +
                    " has an alpha channel, which is dropped: its transparent texels show the colors they store; " +
                    "give the texture a \"border\" color to composite them over");
  }
  return out;
}

std::vector<std::string> texture_seam_warnings(const Scene& scene) {
  std::vector<std::string> out;
  for (const Wrapped& w : wrapped_textures(scene)) {
    const auto tex = scene.textures.find(w.texture);
    if (tex == scene.textures.end() || !periodic_u(*w.shape)) continue;
    if (tex->second.wrap.ends()) continue;  // repeats along neither axis
    const TextureSpec& spec = tex->second;
    std::vector<std::optional<double>> times;
    if (spec.keys.empty()) times.push_back(std::nullopt);
    for (double t : placement_times(spec)) times.push_back(t);
    const bool torus = periodic_v(*w.shape);
    [&] {
      std::optional<Vec2> before[2];  // each seam's step at the time checked before
      std::optional<double> before_time;
      for (const std::optional<double>& t : times) {
        const TextureSpec placed = t ? spec.at(*t) : spec;
        for (bool v_seam : {false, true}) {
          if (v_seam && !torus) continue;
          const Vec2 step = seam_step(placed, v_seam ? Vec2(0, 1) : Vec2(1, 0));
          if (jumps(placed, step)) {
            out.push_back(seam_message(scene, w, placed, t, v_seam, step));
            return;  // one warning a pair
          }
          // The step is continuous in time: whole periods at two times, and different, it passes
          // through fractions in between (a scale keyed from 2 to 4 is 2.5 on the way).
          std::optional<Vec2>& last = before[v_seam];
          const auto changed = [&](const Vec2& a) {
            for (int c = 0; c < 2; ++c)
              if (repeats(placed.wrap[c]) && std::abs(step[c] - a[c]) > 1e-6) return true;
            return false;
          };
          if (t && before_time && last && changed(*last)) {
            out.push_back(step_change_message(scene, w, *before_time, *last, *t, step, v_seam));
            return;
          }
          last = step;
        }
        before_time = t;
      }
    }();
  }
  return out;
}

std::string surface_warning(const Scene& scene, const TexturedMesh& mesh) {
  if (mesh.mesh.triangles.empty()) return empty_surface(scene, mesh.time, scene.mesh.bounds.has_value());
  // Only given bounds can cut the surface: the primitives' own bounds hold it whole (the field is 0
  // at their faces), so nothing is counted without them.
  if (!scene.mesh.bounds || !maybe_open(mesh.mesh)) return "";
  const long long open = count_boundary_edges(mesh.mesh);
  if (open == 0) return "";
  return scene.file.string() + ": the surface reaches the mesh bounds at t = " + short_number(mesh.time) +
         " (/mesh/bounds): the mesh is open there (" + std::to_string(open) +
         " boundary edges); widen the bounds, or remove them to take them from the primitives";
}

std::string surface_warning(const Scene& scene, double time, long long hits) {
  if (hits > 0) return "";
  // No ray hit: an empty surface, or a camera looking away. The ray tracer ignores mesh.bounds, so
  // the surface is meshed within the primitives' bounds to tell which.
  PolygonizeSettings poly;
  poly.resolution = scene.mesh.resolution;
  const bool empty = polygonize(Field(scene.model, scene.iso, time), poly).triangles.empty();
  return empty ? empty_surface(scene, time, false) : "";
}

}  // namespace blobtex
