// The fast paths (grid index, batch, window, lattice, batch projection, value bounds, block
// skipping in the polygonizer) against the plain ones, on random scenes.
#include "model_builders.hpp"
#include "blobtex/field.hpp"
#include "blobtex/mesh.hpp"
#include "field/compiled.hpp"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <string>

using namespace blobtex;
using namespace blobtex::test_models;

namespace {

// A transform of one of the kinds the fast paths tell apart: none, translation, axis scale
// (diagonal), rotation and scale (general).
TransformSpec random_transform(Rng& r) {
  TransformSpec t;
  const int kind = r.pick(4);
  if (kind >= 1) t.translate = r.vec(0.3);
  if (kind >= 2) t.scale = Vec3(r(0.6, 1.4), r(0.6, 1.4), r(0.6, 1.4));
  if (kind == 3) t.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(r(0, 3), r.vec().normalized()));
  return t;
}

// A blend of `count` blobs: mostly wyvill points, some other kernels and skeletons with `mixed`.
Node random_blend(Rng& r, int count, bool mixed, double radius = 0.35) {
  Node node = op(NodeKind::blend, {});
  for (int i = 0; i < count; ++i) {
    const Vec3 c = r.vec();
    Node p = primitive(PointSkeleton{c, radius * r(0.7, 1.3)});
    if (mixed) {
      switch (r.pick(6)) {
        case 0: p.primitive.kernel = Kernel::metaball; break;
        case 1: p.primitive.kernel = Kernel::blinn; break;
        case 2: p.primitive.skeleton = SegmentSkeleton{c, c + r.vec(0.4), radius, radius * r(0.5, 1.2)}; break;
        case 3: p.primitive.skeleton = RingSkeleton{c, r.vec().normalized(), 0.3, 0.12}; break;
        case 4:
          p.primitive.skeleton = PolylineSkeleton{{c, c + r.vec(0.3), c + r.vec(0.5)}, {0.2, 0.3, 0.25}};
          break;
        default: break;
      }
      p.primitive.weight = r(0.7, 1.5);
    }
    if (r.pick(2)) p.transform.fixed = random_transform(r);
    node.children.push_back(std::move(p));
  }
  return node;
}

// A CSG tree over small blends.
Node random_tree(Rng& r) {
  static const NodeKind kinds[] = {NodeKind::union_, NodeKind::intersection, NodeKind::difference, NodeKind::ricci,
                                   NodeKind::blend};
  Node node = op(kinds[r.pick(5)], {random_blend(r, 6, true, 0.5), random_blend(r, 5, false, 0.5)});
  node.ricci_n = r(1.5, 4);
  if (r.pick(2)) node.children.push_back(random_blend(r, 3, true, 0.6));
  return node;
}

// Σ f_i in index order through primitive_sample: the plain sum, no index, no batching (its
// value comes from the gradient's arithmetic, so it agrees to rounding, not bit for bit).
double plain_sum(const Field& f, const Vec3& x) {
  double sum = 0;
  for (int i = 0; i < f.primitive_count(); ++i) sum += f.primitive_sample(i, x).value;
  return sum;
}

std::vector<Vec3> random_points(Rng& r, int n, double spread) {
  std::vector<Vec3> pts;
  for (int k = 0; k < n; ++k) pts.push_back(r.vec(spread));
  return pts;
}

// Clusters of nearby points (what rays and particles batch), then scattered ones.
std::vector<Vec3> batch_points(Rng& r) {
  std::vector<Vec3> pts;
  for (int c = 0; c < 20; ++c) {
    const Vec3 centre = r.vec(1.3);
    for (int k = 0; k < 37; ++k) pts.push_back(centre + r.vec(0.05));
  }
  for (const Vec3& p : random_points(r, 300, 1.6)) pts.push_back(p);
  return pts;
}

void expect_same_sample(const FieldSample& a, const FieldSample& b, const std::string& what) {
  ASSERT_EQ(a.value, b.value) << what;
  ASSERT_EQ(a.gradient.x(), b.gradient.x()) << what;
  ASSERT_EQ(a.gradient.y(), b.gradient.y()) << what;
  ASSERT_EQ(a.gradient.z(), b.gradient.z()) << what;
}

// Every fast evaluation path of `field` against its scalar value()/sample(), bit for bit.
void check_paths(const Field& field, Rng& r, const std::string& what) {
  const std::vector<Vec3> pts = batch_points(r);
  std::vector<double> values(pts.size());
  std::vector<FieldSample> samples(pts.size());
  field.values(pts, values);
  field.samples(pts, samples);
  // The structure-of-arrays form, on the same points.
  std::vector<double> xs, ys, zs, v(pts.size()), gx(pts.size()), gy(pts.size()), gz(pts.size());
  for (const Vec3& p : pts) xs.push_back(p.x()), ys.push_back(p.y()), zs.push_back(p.z());
  field.samples(PointArrays{xs.data(), ys.data(), zs.data(), pts.size()}, SampleArrays{v.data(), gx.data(), gy.data(), gz.data()});
  for (std::size_t k = 0; k < pts.size(); ++k) {
    ASSERT_EQ(values[k], field.value(pts[k])) << what << " batch value " << k;
    expect_same_sample(samples[k], field.sample(pts[k]), what + " batch sample");
    expect_same_sample(FieldSample{v[k], Vec3(gx[k], gy[k], gz[k])}, field.sample(pts[k]), what + " array sample");
  }
  FieldWindow window;
  for (int w = 0; w < 6; ++w) {
    const Vec3 c = r.vec(1.0), half = Vec3(r(0.05, 0.6), r(0.05, 0.6), r(0.05, 0.6));
    window.reset(field, Aabb{c - half, c + half});
    std::vector<Vec3> local;
    for (int k = 0; k < 200; ++k) local.push_back(c + half.cwiseProduct(r.vec(1.2)));  // some outside the box
    std::vector<double> v(local.size());
    std::vector<FieldSample> s(local.size());
    window.values(local, v);
    window.samples(local, s);
    for (std::size_t k = 0; k < local.size(); ++k) {
      ASSERT_EQ(window.value(local[k]), field.value(local[k])) << what << " window value";
      ASSERT_EQ(v[k], field.value(local[k])) << what << " window batch";
      expect_same_sample(window.sample(local[k]), field.sample(local[k]), what + " window sample");
      expect_same_sample(s[k], field.sample(local[k]), what + " window batch sample");
    }
    std::vector<Vec3> projected = local, stopped = local;
    window.project(projected, 4);
    std::vector<FieldSample> start(local.size()), end(local.size());
    const double tolerance = 1e-9;
    window.project(stopped, 4, tolerance, start, end);
    for (std::size_t k = 0; k < local.size(); ++k) {
      const Vec3 p = project_to_surface(field, local[k], 4);
      ASSERT_TRUE(p.x() == projected[k].x() && p.y() == projected[k].y() && p.z() == projected[k].z())
          << what << " projection of " << local[k].transpose();
      expect_same_sample(start[k], field.sample(local[k]), what + " projection start");
      expect_same_sample(end[k], field.sample(stopped[k]), what + " projection end");
      // Stopping below the tolerance leaves the point where the full steps go, give or take a
      // few tolerances (where Newton converges: from points already near the surface).
      if (std::abs(start[k].value - 0.5) < 0.05 && start[k].gradient.norm() > 0.5) {
        ASSERT_LT((stopped[k] - p).norm(), 10 * tolerance) << what << " tolerance stop at " << local[k].transpose();
      }
    }
    // A lattice over the box, with some rows skipped and some partial.
    const int nx = 13, ny = 9, nz = 7;
    std::vector<double> xs(nx), ys(ny), zs(nz);
    for (int i = 0; i < nx; ++i) xs[i] = c.x() - half.x() + 2 * half.x() * i / (nx - 1);
    for (int j = 0; j < ny; ++j) ys[j] = c.y() - half.y() + 2 * half.y() * j / (ny - 1);
    for (int k = 0; k < nz; ++k) zs[k] = c.z() - half.z() + 2 * half.z() * k / (nz - 1);
    std::vector<LatticeRow> rows(ny * nz);
    for (LatticeRow& row : rows) {
      const int a = r.pick(nx + 1), b = r.pick(nx + 1);
      row = r.pick(4) ? LatticeRow{std::min(a, b), std::max(a, b)} : LatticeRow{0, nx};
    }
    std::vector<double> out(nx * ny * nz, -7.0);
    window.values_lattice(xs, ys, zs, rows, out);
    for (int k = 0; k < nz; ++k)
      for (int j = 0; j < ny; ++j)
        for (int i = 0; i < nx; ++i) {
          const LatticeRow row = rows[j + ny * k];
          const double got = out[i + nx * (j + ny * k)];
          if (i < row.begin || i >= row.end) ASSERT_EQ(got, -7.0) << what << " lattice wrote a skipped sample";
          else ASSERT_EQ(got, field.value(Vec3(xs[i], ys[j], zs[k]))) << what << " lattice";
        }
  }
}

// value_range really bounds F over random boxes (sampled densely, corners included).
void check_ranges(const Field& field, Rng& r, const std::string& what) {
  FieldWindow window;
  for (int b = 0; b < 40; ++b) {
    const Vec3 c = r.vec(1.2), half = Vec3::Constant(r(0.01, 0.5)).cwiseProduct(Vec3(r(0.5, 1), r(0.5, 1), r(0.5, 1)));
    const Aabb box{c - half, c + half};
    const ValueRange range = field.value_range(box);
    window.reset(field, box);
    const ValueRange wrange = window.value_range(box);
    ASSERT_LE(range.lo, range.hi) << what;
    // The same box as one cell of a 3×2×2 grid of boxes (value_ranges), its neighbours around it.
    const std::vector<double> xs{box.min.x() - half.x(), box.min.x(), box.max.x(), box.max.x() + half.x()};
    const std::vector<double> ys{box.min.y(), box.max.y(), box.max.y() + half.y()};
    const std::vector<double> zs{box.min.z() - half.z(), box.min.z(), box.max.z()};
    std::vector<ValueRange> grid(3 * 2 * 2);
    window.reset(field, Aabb{Vec3(xs.front(), ys.front(), zs.front()), Vec3(xs.back(), ys.back(), zs.back())});
    window.value_ranges(xs, ys, zs, grid);
    const ValueRange grange = grid[1 + 3 * (0 + 2 * 1)];
    window.reset(field, box);
    for (int k = 0; k < 300; ++k) {
      Vec3 p = c + half.cwiseProduct(r.vec(1));
      if (k < 8) p = Vec3(k & 1 ? box.max.x() : box.min.x(), k & 2 ? box.max.y() : box.min.y(), k & 4 ? box.max.z() : box.min.z());
      const double v = field.value(p);
      ASSERT_LE(range.lo, v) << what << " box " << b;
      ASSERT_GE(range.hi, v) << what << " box " << b;
      ASSERT_LE(wrange.lo, v) << what << " window box " << b;
      ASSERT_GE(wrange.hi, v) << what << " window box " << b;
      ASSERT_LE(grange.lo, v) << what << " grid of boxes " << b;
      ASSERT_GE(grange.hi, v) << what << " grid of boxes " << b;
    }
  }
}

// k(q) and dk/dq of a primitive's kernel: wyvill from DESIGN §2's polynomial in q (an
// independent check of the fast kernels' form in q²), the others through the plain
// kernel_value / kernel_derivative.
std::pair<double, double> formula_kernel(const Primitive& prim, double q) {
  if (prim.kernel != Kernel::wyvill)
    return {kernel_value(prim.kernel, q, prim.blobbiness), kernel_derivative(prim.kernel, q, prim.blobbiness)};
  if (q >= 1) return {0, 0};
  return {1 - 4.0 / 9 * std::pow(q, 6) + 17.0 / 9 * std::pow(q, 4) - 22.0 / 9 * q * q,
          -24.0 / 9 * std::pow(q, 5) + 68.0 / 9 * std::pow(q, 3) - 44.0 / 9 * q};
}

// A point evaluated from its formula in q (square root and all).
FieldSample formula_point(const Field& field, int i, const Vec3& x) {
  const Node& node = field.primitive_node(i);
  const auto& skel = std::get<PointSkeleton>(node.primitive.skeleton);
  const Affine to_local = field.primitive_to_world(i).inverse();
  const Vec3 w = to_local * x - skel.center;
  const double q = w.norm() / skel.radius;
  const auto [k, dk] = formula_kernel(node.primitive, q);
  const Vec3 grad_q = q > 0 ? Vec3(w / (w.norm() * skel.radius)) : Vec3::Zero();
  return {node.primitive.weight * k, to_local.linear().transpose() * (node.primitive.weight * dk * grad_q)};
}

// DESIGN §2's tapered segment from its formula in q = d/R(t) (square root and all):
// ∇q = ∇d/R − (d/R²)∇R, with ∇R = (rb − ra) ab/|ab|² where the nearest point is interior.
// One piece a → b with radii ra → rb at local point p: its distance d and f, ∇f (local).
struct PieceFormula {
  double d = 0;
  FieldSample local;
};
PieceFormula formula_piece(const Vec3& p, const Vec3& a, const Vec3& b, double ra, double rb, const Primitive& prim) {
  const Vec3 ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t_raw = len2 > 0 ? (p - a).dot(ab) / len2 : 0.0, t = std::clamp(t_raw, 0.0, 1.0);
  const Vec3 w = p - (a + t * ab);
  const double d = w.norm(), R = ra + t * (rb - ra), q = d / R;
  const auto [k, dk] = formula_kernel(prim, q);
  const Vec3 grad_d = d > 0 ? Vec3(w / d) : Vec3::Zero();
  const Vec3 grad_R = t_raw > 0 && t_raw < 1 ? Vec3((rb - ra) * ab / len2) : Vec3::Zero();
  const Vec3 grad_q = grad_d / R - (d / (R * R)) * grad_R;
  return {d, {prim.weight * k, prim.weight * dk * grad_q}};
}

// DESIGN §2's tapered segment, or a polyline's nearest piece (the first of equally near
// ones), from the formula in q = d/R(t) (square root and all): ∇q = ∇d/R − (d/R²)∇R, with
// ∇R = (rb − ra) ab/|ab|² where the nearest point is interior.
FieldSample formula_segments(const Field& field, int i, const Vec3& x) {
  const Node& node = field.primitive_node(i);
  std::vector<Vec3> points;
  std::vector<double> radii;
  if (const auto* s = std::get_if<SegmentSkeleton>(&node.primitive.skeleton)) {
    points = {s->a, s->b}, radii = {s->radius, s->radius_b};
  } else {
    const auto& poly = std::get<PolylineSkeleton>(node.primitive.skeleton);
    points = poly.points, radii = poly.radii;
  }
  const Affine to_local = field.primitive_to_world(i).inverse();
  const Vec3 p = to_local * x;
  PieceFormula best;
  best.d = std::numeric_limits<double>::infinity();
  for (std::size_t k = 0; k + 1 < points.size(); ++k) {
    const PieceFormula f = formula_piece(p, points[k], points[k + 1], radii[k], radii[k + 1], node.primitive);
    if (f.d < best.d) best = f;
  }
  return {best.local.value, to_local.linear().transpose() * best.local.gradient};
}

// Each primitive's fast kernel (primitive_sample) against `formula` at random points of its box.
template <class Formula>
void expect_kernel_matches(const Field& field, Rng& r, Formula&& formula) {
  for (int k = 0; k < 3000; ++k) {
    const int i = r.pick(field.primitive_count());
    const Aabb box = field.primitive_bounds(i);
    const Vec3 x = box.center() + 0.5 * box.size().cwiseProduct(r.vec(1));
    const FieldSample fast = field.primitive_sample(i, x), ref = formula(field, i, x);
    ASSERT_NEAR(fast.value, ref.value, 1e-12) << "primitive " << i;
    ASSERT_LT((fast.gradient - ref.gradient).norm(), 1e-12 * std::max(1.0, ref.gradient.norm())) << "primitive " << i;
  }
}

}  // namespace

// Every kernel on `model`'s primitives (blinn with a random blobbiness), one model each.
std::vector<Node> with_each_kernel(const Node& model, Rng& r) {
  std::vector<Node> out;
  for (const Kernel kernel : {Kernel::wyvill, Kernel::metaball, Kernel::blinn}) {
    Node m = model;
    for (Node& p : m.children) p.primitive.kernel = kernel, p.primitive.blobbiness = r(1.5, 8);
    out.push_back(std::move(m));
  }
  return out;
}

TEST(FastPaths, SegmentAndPolylineKernelsMatchTheFormula) {
  Rng r(12);
  for (int scene = 0; scene < 6; ++scene) {
    Node model = op(NodeKind::blend, {});
    for (int i = 0; i < 12; ++i) {
      const Vec3 a = r.vec();
      const Vec3 b = i == 0 ? a : Vec3(a + r.vec(0.6));  // one degenerate segment: a point
      Node p = primitive(SegmentSkeleton{a, b, r(0.2, 0.5), r(0.1, 0.6)});
      if (i % 3 == 2) {  // a polyline of 2 to 4 pieces, one of them degenerate at times
        PolylineSkeleton poly{{a}, {r(0.2, 0.5)}};
        for (int k = 0, n = 2 + r.pick(3); k < n; ++k) {
          poly.points.push_back(r.pick(5) == 0 ? poly.points.back() : Vec3(poly.points.back() + r.vec(0.5)));
          poly.radii.push_back(r(0.1, 0.5));
        }
        p.primitive.skeleton = poly;
      }
      p.primitive.weight = r(0.7, 1.5);
      if (r.pick(2)) p.transform.fixed = random_transform(r);
      model.children.push_back(std::move(p));
    }
    for (const Node& m : with_each_kernel(model, r)) expect_kernel_matches(Field(m, 0.5), r, formula_segments);
  }
}

TEST(FastPaths, PointKernelsMatchTheFormula) {
  Rng r(11);
  for (int scene = 0; scene < 5; ++scene)
    for (const Node& m : with_each_kernel(random_blend(r, 20, false), r)) expect_kernel_matches(Field(m, 0.5), r, formula_point);
}

// A ring from its formula: q = |p − m|/r with m the circle point nearest to p (on the axis, the
// one along n.unitOrthogonal()), ∇q = (p − m)/(|p − m| r).
FieldSample formula_ring(const Field& field, int i, const Vec3& x) {
  const Node& node = field.primitive_node(i);
  const auto& ring = std::get<RingSkeleton>(node.primitive.skeleton);
  const Affine to_local = field.primitive_to_world(i).inverse();
  const Vec3 n = ring.normal.normalized(), w = to_local * x - ring.center;
  const Vec3 radial = w - w.dot(n) * n;
  const Vec3 dir = radial.norm() > 0 ? Vec3(radial.normalized()) : n.unitOrthogonal();
  const Vec3 v = w - ring.major * dir;
  const double q = v.norm() / ring.radius;
  const auto [k, dk] = formula_kernel(node.primitive, q);
  const Vec3 grad_q = q > 0 ? Vec3(v / (v.norm() * ring.radius)) : Vec3::Zero();
  return {node.primitive.weight * k, to_local.linear().transpose() * (node.primitive.weight * dk * grad_q)};
}

TEST(FastPaths, RingKernelsMatchTheFormula) {
  Rng r(14);
  for (int scene = 0; scene < 5; ++scene) {
    Node model = op(NodeKind::blend, {});
    for (int i = 0; i < 10; ++i) {
      Node p = primitive(RingSkeleton{r.vec(), r.vec().normalized() * r(0.5, 2), r(0.1, 0.5), r(0.1, 0.4)});
      p.primitive.weight = r(0.7, 1.5);
      if (r.pick(2)) p.transform.fixed = random_transform(r);
      model.children.push_back(std::move(p));
    }
    for (const Node& m : with_each_kernel(model, r)) expect_kernel_matches(Field(m, 0.5), r, formula_ring);
  }
  // On the axis (every circle point is nearest), the value and the gradient the plain path takes.
  Node axis = op(NodeKind::blend, {primitive(RingSkeleton{Vec3(0, 0, 0), Vec3(0, 0, 1), 0.2, 0.4})});
  const Field field(axis, 0.5);
  const Vec3 x(0, 0, 0.1);
  const FieldSample fast = field.primitive_sample(0, x), ref = formula_ring(field, 0, x);
  EXPECT_NEAR(fast.value, ref.value, 1e-15);
  EXPECT_LT((fast.gradient - ref.gradient).norm(), 1e-14);
  EXPECT_GT(fast.gradient.norm(), 0.1);
}

// The blinn kernel's vectorizable exp against std::exp: within 2 ulp over the range it serves
// (and well beyond), exact at 0, and held at e^−700 below −700.
TEST(FastPaths, ExpNonPositiveIsWithinTwoUlps) {
  Rng r(13);
  double worst = 0;
  for (int k = 0; k < 200000; ++k) {
    const double x = k < 2000 ? -k * 1e-3 : r(-60, 0);
    const double fast = detail::exp_nonpositive(x), ref = std::exp(x);
    worst = std::max(worst, std::abs(fast - ref) / (std::nextafter(ref, 2.0) - ref));
  }
  EXPECT_LE(worst, 2.0);
  EXPECT_EQ(detail::exp_nonpositive(0), 1.0);
  EXPECT_NEAR(detail::exp_nonpositive(-1e9), std::exp(-700.0), 1e-310);
}

TEST(FastPaths, FlatBlendsGiveThePlainBits) {
  Rng r(1);
  for (int scene = 0; scene < 12; ++scene) {
    const int count = std::array<int, 4>{3, 12, 40, 90}[scene % 4];
    const Node model = random_blend(r, count, scene % 2 == 1);
    const Field field(model, 0.5);
    const Node nested_model = op(NodeKind::blend, {model});  // a tree: no index, no batching
    const Field nested(nested_model, 0.5);
    const std::string what = "scene " + std::to_string(scene);
    for (const Vec3& x : random_points(r, 2000, 1.6)) {
      ASSERT_NEAR(field.value(x), plain_sum(field, x), 1e-12) << what;
      ASSERT_NEAR(field.sample(x).value, field.value(x), 1e-12) << what;
      ASSERT_EQ(field.value(x), nested.value(x)) << what;
      expect_same_sample(field.sample(x), nested.sample(x), what);
    }
    // Held polyline pieces (a particle's crease choices, from its start): the flat blend's own
    // loop and the tree walk agree bit for bit, at points around the start.
    int held = 0;
    for (const Vec3& start : random_points(r, 60, 1.2)) {
      const std::vector<int> flat_choices = field.crease_choices(start), nested_choices = nested.crease_choices(start);
      ASSERT_EQ(flat_choices.empty(), nested_choices.empty()) << what;
      if (flat_choices.empty()) continue;
      for (int k = 0; k < 40; ++k) {
        const Vec3 x = start + r.vec(0.4);
        const FieldSample a = field.sample(x, flat_choices);
        held += a.value != 0;
        expect_same_sample(a, nested.sample(x, nested_choices), what + " held");
      }
    }
    if (scene % 2 == 1) {
      EXPECT_GT(held, 0) << what;  // mixed scenes have polylines
    }
    check_paths(field, r, what);
    check_paths(nested, r, what + " nested");
  }
}

TEST(FastPaths, TreesGiveThePlainBits) {
  Rng r(2);
  for (int scene = 0; scene < 10; ++scene) {
    const Node model = random_tree(r);
    const Field field(model, 0.5);
    check_paths(field, r, "tree " + std::to_string(scene));
  }
}

// Blends of many children inside a tree get a grid over their children: the same bits as the
// window paths (which walk every live child) and as each blend evaluated on its own.
TEST(FastPaths, IndexedBlendsInTreesGiveThePlainBits) {
  Rng r(4);
  static const NodeKind kinds[] = {NodeKind::union_, NodeKind::intersection, NodeKind::difference, NodeKind::ricci};
  for (int scene = 0; scene < 8; ++scene) {
    const Node a = random_blend(r, 12 + r.pick(30), scene % 2 == 1), b = random_blend(r, 9 + r.pick(20), false);
    const Field field(op(kinds[scene % 4], {a, op(NodeKind::blend, {b})}), 0.5);
    const Field fa(a, 0.5), fb(b, 0.5);
    const std::string what = "tree of large blends " + std::to_string(scene);
    check_paths(field, r, what);
    const Field sum(op(NodeKind::blend, {a, b}), 0.5);
    for (const Vec3& x : random_points(r, 2000, 1.6)) {
      ASSERT_NEAR(sum.value(x), fa.value(x) + fb.value(x), 1e-12) << what;
      ASSERT_LT((sum.sample(x).gradient - fa.sample(x).gradient - fb.sample(x).gradient).norm(), 1e-12) << what;
    }
  }
}

// Field::flat_until (the tracer's flat-space strides): along [a, a + t(b − a)) every primitive
// is exactly 0 with a zero gradient; the flat blend (grid) and its tree form agree exactly; a
// segment starting in a support gets 0; a lone point's ball is entered where the sphere is.
void check_flat_until(const Field& field, const Field* twin, Rng& r, const std::string& what) {
  int partial = 0;
  for (int k = 0; k < 400; ++k) {
    const Vec3 a = r.vec(1.8), b = a + r.vec(k % 2 ? 0.2 : 1.5);
    const double t = field.flat_until(a, b);
    ASSERT_TRUE(t >= 0 && t <= 1) << what;
    if (twin) {
      ASSERT_EQ(t, twin->flat_until(a, b)) << what << " segment " << k;
    }
    partial += t > 0 && t < 1;
    for (int j = 0; t > 0 && j < 40; ++j) {  // [a, a + t(b − a)) is flat
      const Vec3 x = a + (t * j / 40.0) * (b - a);
      for (int i = 0; i < field.primitive_count(); ++i) {
        const FieldSample f = field.primitive_sample(i, x);
        ASSERT_TRUE(f.value == 0 && f.gradient.isZero(0)) << what << ": primitive " << i << " at t = " << t * j / 40;
      }
    }
  }
  EXPECT_GT(partial, 20) << what;  // the segments do meet supports part way
  for (int i = 0; i < field.primitive_count(); ++i) {  // from inside a support
    const Vec3 inside = field.primitive_bounds(i).center();
    if (field.primitive_sample(i, inside).value > 0) {
      ASSERT_EQ(field.flat_until(inside, Vec3(5, 5, 5)), 0.0) << what;
    }
  }
}

TEST(FastPaths, FlatUntilIsSoundAndTheSameForFlatAndTreeForms) {
  Rng r(6);
  for (int scene = 0; scene < 6; ++scene) {
    const Node model = random_blend(r, 30, scene % 2 == 1);
    const Field field(model, 0.5), nested(op(NodeKind::blend, {model}), 0.5);
    check_flat_until(field, &nested, r, "blend " + std::to_string(scene));
    check_flat_until(Field(random_tree(r), 0.5), nullptr, r, "tree " + std::to_string(scene));
  }
  const Field lone(primitive(PointSkeleton{Vec3(0.2, 0, 0), 0.5}), 0.5);
  EXPECT_NEAR(lone.flat_until(Vec3(3.2, 0, 0), Vec3(0.2, 0, 0)), 2.5 / 3, 1e-9);  // the ball, not its box
  EXPECT_EQ(lone.flat_until(Vec3(3, 0.51, 0), Vec3(-3, 0.51, 0)), 1.0);            // passes above it
  EXPECT_EQ(lone.flat_until(Vec3(0.2, 0, 0), Vec3(3, 0, 0), 0), 0.0);              // own primitive, inside
}

// A segment's and a polyline's flat space ends at their capsules (radius the larger end
// radius), not at their boxes: a line past a box corner stays flat until it meets one.
TEST(FastPaths, FlatUntilEndsAtASegmentsCapsule) {
  const Field segment(primitive(SegmentSkeleton{Vec3(0, 0, 0), Vec3(1, 0, 0), 0.5, 0.5}), 0.5);
  // Beside the side, 0.3 off the axis: the capsule at z = ±0.4, the box at ±0.5.
  EXPECT_NEAR(segment.flat_until(Vec3(0.5, 0.3, 3), Vec3(0.5, 0.3, -3)), 2.6 / 6, 1e-9);
  // Beyond the end b, 0.3 past it: its ball at z = ±0.4.
  EXPECT_NEAR(segment.flat_until(Vec3(1.3, 0, 3), Vec3(1.3, 0, -3)), 2.6 / 6, 1e-9);
  // Through the box's corner region only, and from inside.
  EXPECT_EQ(segment.flat_until(Vec3(1.45, 0.45, 3), Vec3(1.45, 0.45, -3)), 1.0);
  EXPECT_EQ(segment.flat_until(Vec3(0.5, 0.1, 0), Vec3(0.5, 3, 0)), 0.0);
  // Tapered: the larger radius bounds it (0.5 here, at a).
  const Field taper(primitive(SegmentSkeleton{Vec3(0, 0, 0), Vec3(1, 0, 0), 0.5, 0.2}), 0.5);
  EXPECT_NEAR(taper.flat_until(Vec3(0.5, 0.3, 3), Vec3(0.5, 0.3, -3)), 2.6 / 6, 1e-9);
  // A polyline: the union of its pieces' capsules, here the second piece's (along y from (1, 0, 0)).
  const Field bent(primitive(PolylineSkeleton{{Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(1, 1, 0)}, {0.4, 0.4, 0.4}}), 0.5);
  EXPECT_NEAR(bent.flat_until(Vec3(1.3, 0.7, 3), Vec3(1.3, 0.7, -3)), (3 - std::sqrt(0.16 - 0.09)) / 6, 1e-9);
  // With a held piece (a particle's crease choice) only that piece's capsule counts: the line
  // passes the first piece (along x) at distance √0.58 > 0.4, and enters the second as above.
  // The same in a flat blend, with and without its grid (8 or more primitives), and for the
  // polyline as an own primitive.
  const Vec3 over(1.3, 0.7, 3), under(1.3, 0.7, -3);
  for (int blobs : {1, 9}) {
    Node blend = op(NodeKind::blend, {primitive(PolylineSkeleton{{Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(1, 1, 0)}, {0.4, 0.4, 0.4}})});
    for (int i = 0; i < blobs; ++i) blend.children.push_back(primitive(PointSkeleton{Vec3(6 + i, 6, 6), 0.3}));
    const Field held(blend, 0.5);
    const std::vector<int> on_first = held.crease_choices(Vec3(0.5, 0.1, 0)), on_second = held.crease_choices(Vec3(1.1, 0.5, 0));
    EXPECT_EQ(held.flat_until(over, under, -1, on_first), 1.0) << blobs;
    EXPECT_NEAR(held.flat_until(over, under, -1, on_second), (3 - std::sqrt(0.16 - 0.09)) / 6, 1e-9) << blobs;
    EXPECT_EQ(held.flat_until(over, under, -1, {}), held.flat_until(over, under)) << blobs;
    EXPECT_EQ(held.flat_until(over, under, 0, std::vector<int>{0}), 1.0) << blobs;
    EXPECT_EQ(held.flat_until(over, under, 0, std::vector<int>{1}), held.flat_until(over, under, 0)) << blobs;
  }
  // A ring: its torus (circle of radius 1.5 in the xy plane, tube 0.4), not its box
  // [−1.9, 1.9]² × [−0.4, 0.4]. Down through the tube, into it from the hole, and through the
  // hole, which the box would have called a support.
  const Field ring(primitive(RingSkeleton{Vec3::Zero(), Vec3(0, 0, 1), 1.5, 0.4}), 0.5);
  EXPECT_NEAR(ring.flat_until(Vec3(1.5, 0, 3), Vec3(1.5, 0, -3)), 2.6 / 6, 1e-9);
  EXPECT_NEAR(ring.flat_until(Vec3(0, 0, 0), Vec3(3, 0, 0)), 1.1 / 3, 1e-9);
  EXPECT_NEAR(ring.flat_until(Vec3(-3, 0, 0), Vec3(3, 0, 0)), 1.1 / 6, 1e-9);
  EXPECT_EQ(ring.flat_until(Vec3(0, 0, 3), Vec3(0, 0, -3)), 1.0);
  EXPECT_EQ(ring.flat_until(Vec3(1.5, 0, 0.2), Vec3(3, 3, 3)), 0.0);  // from inside the tube
  // A line that passes over the tube at height 0.41 (the tube's top is at 0.4) stays flat.
  EXPECT_EQ(ring.flat_until(Vec3(-3, 0, 0.41), Vec3(3, 0, 0.41)), 1.0);
  // Translated and scaled primitives: the same in their own frames.
  Node moved = primitive(SegmentSkeleton{Vec3(0, 0, 0), Vec3(1, 0, 0), 0.5, 0.5});
  moved.transform.fixed.translate = Vec3(2, 0, 0);
  moved.transform.fixed.scale = Vec3(1, 2, 1);  // radius 1 along y
  EXPECT_NEAR(Field(moved, 0.5).flat_until(Vec3(2.5, 0.6, 3), Vec3(2.5, 0.6, -3)), (3 - 0.4) / 6, 1e-9);
  // In a grid (8 or more primitives) the walk agrees with the tree form.
  Node many = op(NodeKind::blend, {});
  for (int i = 0; i < 12; ++i)
    many.children.push_back(primitive(SegmentSkeleton{Vec3(0.4 * i, 0, 0), Vec3(0.4 * i + 0.3, 0, 0), 0.2, 0.2}));
  const Field grid(many, 0.5), tree(op(NodeKind::blend, {many}), 0.5);
  for (double y : {0.1, 0.15, 0.19, 0.21}) {
    const Vec3 a(-1, y, 0.15), b(6, y, 0.15);
    EXPECT_EQ(grid.flat_until(a, b), tree.flat_until(a, b)) << y;
  }
  EXPECT_NEAR(grid.flat_until(Vec3(0.15, 0.1, 3), Vec3(0.15, 0.1, -3)), (3 - std::sqrt(0.04 - 0.01)) / 6, 1e-9);
}

TEST(FastPaths, ValueRangeBoundsTheField) {
  Rng r(3);
  for (int scene = 0; scene < 8; ++scene) {
    const Node flat = random_blend(r, 30, scene % 2 == 1);
    check_ranges(Field(flat, 0.5), r, "blend " + std::to_string(scene));
    const Node tree = random_tree(r);
    check_ranges(Field(tree, 0.5), r, "tree " + std::to_string(scene));
  }
  // A box far from everything is exactly zero; one around a lone blob's centre reaches its peak.
  const Node lone = primitive(PointSkeleton{Vec3::Zero(), 1});
  const Field field(lone, 0.5);
  const ValueRange far = field.value_range(Aabb{Vec3::Constant(5), Vec3::Constant(6)});
  EXPECT_EQ(far.lo, 0);
  EXPECT_EQ(far.hi, 0);
  const ValueRange centre = field.value_range(Aabb{Vec3::Constant(-0.1), Vec3::Constant(0.1)});
  EXPECT_NEAR(centre.hi, 1, 1e-6);
  EXPECT_GT(centre.lo, 0.9);
}

namespace {

TriangleMesh mesh_of(const Field& field, int resolution, PolygonizeStats* stats = nullptr) {
  PolygonizeSettings s;
  s.resolution = resolution;
  return polygonize(field, s, stats);
}

// Same vertices (within 1e-9, in order and after sorting), same triangles, same V, E, F, χ.
void expect_same_mesh(const TriangleMesh& a, const TriangleMesh& b, const std::string& what) {
  ASSERT_EQ(a.positions.size(), b.positions.size()) << what;
  ASSERT_EQ(a.triangles.size(), b.triangles.size()) << what;
  double worst = 0;
  for (std::size_t v = 0; v < a.positions.size(); ++v) worst = std::max(worst, (a.positions[v] - b.positions[v]).norm());
  EXPECT_LE(worst, 1e-9) << what;
  auto sorted = [](std::vector<Vec3> p) {
    std::sort(p.begin(), p.end(), [](const Vec3& x, const Vec3& y) {
      return std::lexicographical_compare(x.data(), x.data() + 3, y.data(), y.data() + 3);
    });
    return p;
  };
  const std::vector<Vec3> sa = sorted(a.positions), sb = sorted(b.positions);
  for (std::size_t v = 0; v < sa.size(); ++v) ASSERT_LE((sa[v] - sb[v]).norm(), 1e-9) << what << " sorted vertex " << v;
  EXPECT_TRUE(a.triangles == b.triangles) << what;
  const MeshMeasures ma = measure(a), mb = measure(b);
  EXPECT_EQ(ma.vertices, mb.vertices) << what;
  EXPECT_EQ(ma.edges, mb.edges) << what;
  EXPECT_EQ(ma.triangles, mb.triangles) << what;
  EXPECT_EQ(ma.euler_characteristic, mb.euler_characteristic) << what;
  EXPECT_EQ(ma.boundary_edges, 0) << what;
  EXPECT_EQ(ma.nonmanifold_edges, 0) << what;
}

}  // namespace

// The polygonizer on a flat blend (grid index, separable lattice, SoA batches, per-primitive
// bounds) against the same model as a tree (no index, point-by-point, bounds composed through
// the operators): the same mesh, on one thread or two.
TEST(FastPaths, FlatAndTreeFieldsGiveTheSameMesh) {
  Rng r(4);
  for (int scene = 0; scene < 6; ++scene) {
    const Node model = random_blend(r, std::array<int, 3>{10, 30, 60}[scene % 3], scene % 2 == 1);
    const Node nested_model = op(NodeKind::blend, {model});
    const Field flat(model, 0.5), nested(nested_model, 0.5);
    const std::string what = "scene " + std::to_string(scene);
    PolygonizeStats fast_stats, plain_stats;
    const TriangleMesh fast = mesh_of(flat, 70, &fast_stats), plain = mesh_of(nested, 70, &plain_stats);
    ASSERT_GT(fast.triangles.size(), 500u) << what;
    expect_same_mesh(fast, plain, what);
    TriangleMesh one;
    {
      tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 1);
      one = mesh_of(flat, 70);
    }
    expect_same_mesh(fast, one, what + " one thread");
    EXPECT_TRUE(fast.normals == one.normals) << what;
  }
}

// Trees whose bounds skip blocks (inside and outside) get closed meshes, the same on any
// thread count.
TEST(FastPaths, TreesMeshTheSameOnAnyThreadCount) {
  Rng r(5);
  for (int scene = 0; scene < 5; ++scene) {
    const Node model = random_tree(r);
    const Field field(model, 0.5);
    const TriangleMesh many = mesh_of(field, 60);
    TriangleMesh one;
    {
      tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 1);
      one = mesh_of(field, 60);
    }
    expect_same_mesh(many, one, "tree " + std::to_string(scene));
  }
}
