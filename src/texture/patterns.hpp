// Procedural texture patterns rendered into level-0 images (internal to src/texture).
#pragma once

#include "blobtex/texture.hpp"

namespace blobtex::detail {

// Texels per cell for a pattern of cells_u × cells_v cells: 64, fewer so that no side exceeds
// 4096, never below 1. Throws InputError for a cell count outside 1…16384.
int texels_per_cell(int cells_u, int cells_v, const char* what);

Image render_checker(const CheckerPattern& pattern);
Image render_uvgrid(const UvGridPattern& pattern);
Image render_skin(const SkinPattern& pattern);

}  // namespace blobtex::detail
