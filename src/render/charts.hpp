// Private: the charts of a baked atlas (bake_atlas) — cutting a mesh into pieces that flatten
// without overlap (charts.cpp), and packing them into one image (packing.cpp).
#pragma once

#include "blobtex/atlas.hpp"

#include <vector>

namespace blobtex::atlas_detail {

// A connected piece of the mesh whose triangles face one way, flattened by orthographic
// projection onto the plane spanned by `u_axis` and `v_axis` (u × v points out of the surface,
// so every triangle keeps its orientation). The projections of its triangles do not overlap.
struct Chart {
  std::vector<int> triangles;  // indices into the mesh, ascending
  Vec3 u_axis = Vec3::UnitX(), v_axis = Vec3::UnitY();
  Vec2 min = Vec2::Zero(), max = Vec2::Zero();  // extent of the projected corners
  Vec2 project(const Vec3& p) const { return {p.dot(u_axis), p.dot(v_axis)}; }
};

// Cuts the mesh into charts: each triangle takes the axis direction (±x, ±y, ±z) nearest its
// normal, isolated triangles and small islands join the neighbours they agree with well enough,
// and each connected piece of one direction becomes a chart, split further while its projection
// overlaps itself. Every triangle is in exactly one chart.
std::vector<Chart> make_charts(const TriangleMesh& mesh);

// Where a chart's rectangle sits in the atlas, in texels from the image's lower left corner
// (x right, y up). The chart's projected point p lands at `origin + (p − chart.min)·density`.
struct Placement {
  int x = 0, y = 0, width = 0, height = 0;
  Vec2 origin = Vec2::Zero();  // (x, y) plus the gutter
};

struct Packing {
  double density = 0;  // texels per scene unit
  int width = 0, height = 0;
  std::vector<Placement> at;  // per chart
};

// Packs the charts' rectangles (each with `settings.gutter` texels around its projection) on a
// skyline into a roughly square image, turning some by a quarter (which rewrites their axes and
// extent), at the largest density that fits settings.max_side, at most `max_edge_texels` texels
// along the mesh's median edge and at least `min_edge_texels` (the image then grows past
// max_side, up to SceneLimits::max_texture_side). Rectangles start and end on multiples of 4
// texels, so that a viewer's first two coarser mip levels never mix two of them in one texel.
// Throws std::invalid_argument when the settings are out of range or the charts do not fit the
// largest image.
// `most`: a further bound on the density, texels per scene unit (0: none; see
// AtlasSettings::texture_texels).
Packing pack_charts(const TriangleMesh& mesh, std::vector<Chart>& charts, const AtlasSettings& settings,
                    double most = 0);

}  // namespace blobtex::atlas_detail
