#include "blobtex/blending.hpp"

#include <Eigen/SVD>

#include <cmath>

namespace blobtex {

PolarDecomposition polar_decompose(const Mat3& a) {
  const Eigen::JacobiSVD<Mat3> svd(a, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 q = svd.matrixU() * svd.matrixV().transpose();
  Mat3 s = svd.matrixV() * svd.singularValues().asDiagonal() * svd.matrixV().transpose();
  if (q.determinant() < 0) {  // keep Q a rotation; the reflection moves into S
    q = -q;
    s = -s;
  }
  return {q, s};
}

namespace {

// A unit dual quaternion q_r + ε q_d for the rigid motion x ↦ R x + t.
struct DualQuaternion {
  Eigen::Quaterniond real, dual;
};

DualQuaternion to_dual(const Mat3& rotation, const Vec3& t) {
  DualQuaternion d;
  d.real = Eigen::Quaterniond(rotation).normalized();
  const Eigen::Quaterniond tq(0, t.x(), t.y(), t.z());
  d.dual.coeffs() = 0.5 * (tq * d.real).coeffs();
  return d;
}

int largest(std::span<const double> alpha) {
  int best = 0;
  for (int i = 1; i < static_cast<int>(alpha.size()); ++i)
    if (alpha[i] > alpha[best]) best = i;
  return best;
}

BlendedTransform blend_rigid(std::span<const Affine> m, std::span<const double> alpha) {
  const int ref = largest(alpha);
  const DualQuaternion ref_dq = to_dual(polar_decompose(m[ref].linear()).rotation, m[ref].translation());
  Eigen::Vector4d real = Eigen::Vector4d::Zero(), dual = Eigen::Vector4d::Zero();
  Mat3 stretch = Mat3::Zero();
  double total = 0;
  for (std::size_t i = 0; i < m.size(); ++i) {
    if (alpha[i] == 0) continue;
    const PolarDecomposition p = polar_decompose(m[i].linear());
    // x ↦ Q S x + t: stretch first, then the rigid motion (Q, t).
    DualQuaternion d = to_dual(p.rotation, m[i].translation());
    const double sign = d.real.coeffs().dot(ref_dq.real.coeffs()) < 0 ? -1.0 : 1.0;  // antipodality
    real += alpha[i] * sign * d.real.coeffs();
    dual += alpha[i] * sign * d.dual.coeffs();
    stretch += alpha[i] * p.stretch;
    total += alpha[i];
  }
  stretch /= total;
  const double n = real.norm();
  Eigen::Quaterniond qr, qd;
  qr.coeffs() = real / n;
  qd.coeffs() = dual / n;
  qd.coeffs() -= qr.coeffs().dot(qd.coeffs()) * qr.coeffs();  // make it a unit dual quaternion
  const Eigen::Quaterniond t = qd * qr.conjugate();
  BlendedTransform out;
  out.transform.linear() = qr.toRotationMatrix() * stretch;
  out.transform.translation() = 2 * t.vec();
  out.determinant = out.transform.linear().determinant();
  return out;
}

}  // namespace

BlendedTransform blend_transforms(std::span<const Affine> m, std::span<const double> alpha, BlendMode mode) {
  if (mode == BlendMode::rigid) return blend_rigid(m, alpha);
  BlendedTransform out;
  Mat4 sum = Mat4::Zero();
  double total = 0;
  for (std::size_t i = 0; i < m.size(); ++i) {
    if (alpha[i] == 0) continue;
    sum += alpha[i] * m[i].matrix();
    total += alpha[i];
  }
  out.transform.matrix() = sum / total;
  out.transform.matrix().row(3) << 0, 0, 0, 1;
  out.determinant = out.transform.linear().determinant();
  if (!(std::abs(out.determinant) >= 1e-12)) {
    out.collapsed = true;
    out.transform = m[largest(alpha)];
  }
  return out;
}

}  // namespace blobtex
