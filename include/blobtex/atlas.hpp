// Texture atlases: a mesh's texture layers, blended as the rasterizer blends them, baked into
// one image with a chart per triangle, so that formats with one uv set (glTF, OBJ) can carry a
// color-blend surface (docs/method.md §8).
#pragma once

#include "blobtex/common.hpp"
#include "blobtex/mesh.hpp"
#include "blobtex/render.hpp"
#include "blobtex/texture.hpp"

namespace blobtex {

// Settings of bake_atlas.
struct AtlasSettings {
  int max_side = 2048;  // the atlas's largest side in texels, grown (up to 16384) when the cells
                        // of min_cell texels would not fit
  int max_cell = 64;    // at most this many texels a side per cell (a pair of triangles)
  int min_cell = 5;     // at least this many (a cell's second triangle then spans 2 texels a leg)
  Progress progress;    // reported per block of cells; cancel to stop (throws Cancelled)
};

// A mesh whose triangles each have three vertices of their own (positions and normals copied
// from the source's corners) and uvs into `image`, which holds the baked color of every
// triangle in its chart. Sample it with clamp-to-edge, best without mipmaps: a chart's bilinear
// footprint stays inside its own texels; coarser mip levels reach further, into the margin
// that cells of 12 texels and more keep around their charts (a twelfth of the cell), and past
// it when the atlas is minified more than that.
struct BakedAtlas {
  TriangleMesh mesh;
  Image image;
  int cell = 0;  // texels a side of each cell (one or two triangles a cell)
};

// Bakes input.layers over input.mesh. Triangles that share an edge are paired into square
// cells (greedily, in the Morton order of their centroids), the first as the right triangle at
// the cell's lower left, the second turned by a half turn at its upper right, the shared edge
// along both hypotenuses with its ends on the same sides, so that colors across the diagonal
// belong to the same surface points; a triangle left unpaired has a cell of its own. The
// charts keep apart by a margin (a twelfth of the cell) and a texel diagonal, so that bilinear
// lookups inside one chart never read another's texels, and the cells follow a Hilbert curve
// over the atlas, so that neighbouring cells hold nearby surface (the positions it leaves
// empty mirror a neighbouring cell). A texel takes the blend
// Σ w_l·texture_l(uv_l) / Σ w_l (base_color where the weights vanish) at its centre, with uv_l
// and w_l interpolated linearly over the triangle (periodic layers unwrapped per triangle, as
// the rasterizer does) and each texture sampled over the texel's footprint. Texels outside a
// chart repeat the nearest colors of its edge (a gutter). Throws std::invalid_argument when the
// cells cannot fit 16384² at min_cell texels, or the input is inconsistent.
BakedAtlas bake_atlas(const RasterInput& input, const AtlasSettings& settings = {});

}  // namespace blobtex
