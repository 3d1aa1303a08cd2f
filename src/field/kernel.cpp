#include "compiled.hpp"

#include <cmath>

namespace blobtex {

using detail::kBlinnCutoff;

double kernel_reach(Kernel kernel, double blobbiness) {
  if (kernel == Kernel::blinn) return std::sqrt(-std::log(kBlinnCutoff) / blobbiness);
  return 1.0;
}

double kernel_value(Kernel kernel, double q, double b) {
  switch (kernel) {
    case Kernel::wyvill: {
      if (q >= 1) return 0;
      const double s = q * q;
      return 1 + s * (-22.0 / 9 + s * (17.0 / 9 - s * 4.0 / 9));
    }
    case Kernel::metaball:
      if (q <= 1.0 / 3) return 1 - 3 * q * q;
      if (q <= 1) return 1.5 * (1 - q) * (1 - q);
      return 0;
    case Kernel::blinn: {
      const double v = std::exp(-b * q * q);
      return v < kBlinnCutoff ? 0 : v;
    }
  }
  return 0;
}

double kernel_derivative(Kernel kernel, double q, double b) {
  switch (kernel) {
    case Kernel::wyvill: {
      if (q >= 1) return 0;
      const double s = q * q;
      return q * (-44.0 / 9 + s * (68.0 / 9 - s * 24.0 / 9));
    }
    case Kernel::metaball:
      if (q <= 1.0 / 3) return -6 * q;
      if (q <= 1) return -3 * (1 - q);
      return 0;
    case Kernel::blinn: {
      const double v = std::exp(-b * q * q);
      return v < kBlinnCutoff ? 0 : -2 * b * q * v;
    }
  }
  return 0;
}

}  // namespace blobtex
