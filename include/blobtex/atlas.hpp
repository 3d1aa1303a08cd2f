// Texture atlases: a mesh's texture layers, blended as the rasterizer blends them, baked into
// one image of charts, so that formats with one uv set (glTF, OBJ) can carry a color-blend
// surface (docs/method.md §8).
#pragma once

#include "blobtex/common.hpp"
#include "blobtex/mesh.hpp"
#include "blobtex/render.hpp"
#include "blobtex/texture.hpp"

namespace blobtex {

// Settings of bake_atlas.
struct AtlasSettings {
  int max_side = 2048;           // the atlas's largest side in texels (16…16384), exceeded (up to
                                 // 16384) only when min_edge_texels needs more
  double max_edge_texels = 64;   // texels along the mesh's median edge, at most (small meshes
                                 // get small atlases)
  double min_edge_texels = 2;    // and at least
  // And at most this many times the layers' own texel density (texels of their textures per
  // scene unit, where the map stretches most, at the median triangle by area), so that an
  // atlas holds no more texels than the textures have detail for (a coarse mesh's median edge
  // alone asked for 64 texels each); min_edge_texels still holds. 0: no such bound.
  double texture_texels = 2;
  int gutter = 4;                // texels around every chart holding its edge's colors (1…64)
  Progress progress;             // reported per chart; cancel to stop (throws Cancelled)
};

// A mesh that shares its vertices within each chart (positions and normals copied from the
// source; a vertex on a chart's border has a copy per chart), its triangles in the source's
// order, with uvs into `image`, which holds the baked color of every chart.
struct BakedAtlas {
  TriangleMesh mesh;
  Image image;
  int charts = 0;
  double density = 0;  // texels per scene unit
};

// Bakes input.layers over input.mesh into an atlas of charts:
// - Each triangle takes the axis direction (±x, ±y, ±z) nearest its normal; borders are
//   smoothed and small islands join their neighbours; each connected piece of one direction is
//   a chart, flattened by orthographic projection onto the plane across its mean normal (no
//   triangle turns over or grows, and none keeps less than 0.35 of its width across). A chart
//   whose projection overlaps itself is halved until no piece does.
// - All charts share one density (texels per scene unit) and are packed bottom-left on a
//   skyline (upright or turned by a quarter) into a roughly square image, each in a rectangle
//   with `gutter` texels around it, starting and ending on multiples of 4 texels.
// - A texel takes, at the surface point nearest its centre (gutter texels take the chart edge's
//   nearest point), the blend Σ w_l·texture_l(uv_l) / Σ w_l (base_color where the weights
//   vanish), with uv_l and w_l interpolated linearly over the triangle (periodic layers unwrapped
//   per triangle, as the rasterizer does) and each texture sampled over the texel's footprint.
//   Texels outside every chart's gutter take the average of the nearby charts (push–pull), so
//   that coarse mip levels darken nothing.
// With a gutter of 2 or more, bilinear lookups inside a chart at mip levels 0 and 1 (2 × 2 box
// filtered) read only its own texels; coarser levels mix neighbouring charts along their
// borders. Throws std::invalid_argument for settings out of range, an inconsistent input, or
// charts that do not fit 16384² at min_edge_texels.
BakedAtlas bake_atlas(const RasterInput& input, const AtlasSettings& settings = {});

}  // namespace blobtex
