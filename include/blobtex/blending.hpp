// Blending of primitive transforms for transform-blend (paper §5.2, DESIGN §2 "rigid" blending).
#pragma once

#include "blobtex/common.hpp"
#include "blobtex/scene.hpp"

#include <span>

namespace blobtex {

// Polar decomposition A = Q·S of a 3×3 matrix: Q a proper rotation, S symmetric (a reflection,
// if any, goes into S).
struct PolarDecomposition {
  Mat3 rotation;
  Mat3 stretch;
};
PolarDecomposition polar_decompose(const Mat3& a);

// The blended transform M_c of a particle.
struct BlendedTransform {
  Affine transform = Affine::Identity();
  double determinant = 1;   // det of the linear part as blended (before any collapse fallback)
  bool collapsed = false;   // |det| < 1e-12: `transform` is then the largest-α primitive's own
};

// M_c = Σ α_i M_i (linear: entrywise), or rigid: rotation+translation blended as unit dual
// quaternions sign-aligned to the largest α, stretch blended linearly. Weights need not be
// normalized; zero weights are skipped.
BlendedTransform blend_transforms(std::span<const Affine> transforms, std::span<const double> alpha, BlendMode mode);

}  // namespace blobtex
