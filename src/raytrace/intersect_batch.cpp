// Batched ray–surface intersection: the rays march in lockstep (RayMarch, the scalar query's own
// state machine), each round's points evaluated by one Field::values call; before the spans are
// built, the primitives' boxes are culled once per packet of neighbouring rays.
#include "march.hpp"

#include <algorithm>
#include <stdexcept>

namespace blobtex {

namespace raytrace_detail {

void PacketBounds::add(const Ray& ray, double lo, double hi) {
  o_lo = o_lo.cwiseMin(ray.origin), o_hi = o_hi.cwiseMax(ray.origin);
  d_lo = d_lo.cwiseMin(ray.direction), d_hi = d_hi.cwiseMax(ray.direction);
  t_lo = std::min(t_lo, lo), t_hi = std::max(t_hi, hi);
}

namespace {

// Rounding is monotone, so the bounds below already hold for clip_box's rounded parameters; this
// moves them out by a further 1e-12 relative (never NaN for an infinite x) as a margin.
double widen(double x, bool grow) { return x * (grow == (x > 0) ? 1 + 1e-12 : 1 - 1e-12); }

}  // namespace

// Interval slab test. An axis along which some direction may be zero gives no bound (clip_box's
// d == 0 case); a negative one is mirrored, so that entry is always through the min face.
bool may_hit(const Aabb& box, const PacketBounds& p) {
  if (box.empty() || p.empty()) return false;
  double lo = p.t_lo, hi = p.t_hi;
  for (int k = 0; k < 3; ++k) {
    double o_lo = p.o_lo[k], o_hi = p.o_hi[k], d_lo = p.d_lo[k], d_hi = p.d_hi[k], b_min = box.min[k], b_max = box.max[k];
    if (!(d_lo > 0 || d_hi < 0)) continue;
    if (d_hi < 0) {
      std::swap(o_lo, o_hi), std::swap(d_lo, d_hi), std::swap(b_min, b_max);
      o_lo = -o_lo, o_hi = -o_hi, d_lo = -d_lo, d_hi = -d_hi, b_min = -b_min, b_max = -b_max;
    }
    const double enter = b_min - o_hi, leave = b_max - o_lo;  // least and greatest numerators
    lo = std::max(lo, widen(enter / (enter >= 0 ? d_hi : d_lo), false));
    hi = std::min(hi, widen(leave / (leave >= 0 ? d_lo : d_hi), true));
  }
  return lo <= hi;
}

namespace {

constexpr size_t kPacket = 64;  // rays per culling packet, consecutive in the caller's order

// Reused per thread: one batch's marches and buffers.
struct Batch {
  std::vector<RayMarch> marches;
  std::vector<double> lo, hi;
  std::vector<char> live;             // passed the field's box
  std::vector<size_t> begin, end;     // each ray's spans in `spans`
  std::vector<Span> spans;
  std::vector<int> candidates, active, sampling;
  std::vector<Vec3> points;
  std::vector<double> values;
  std::vector<FieldSample> samples;
  SpanScratch scratch;
};

// Clips every ray to the field's box and builds the spans of those that meet some primitive.
void build_all_spans(const SurfaceIntersector::Impl& im, std::span<const RayQuery> q, Batch& b) {
  const size_t n = q.size();
  b.lo.resize(n), b.hi.resize(n), b.live.resize(n), b.begin.assign(n, 0), b.end.assign(n, 0);
  b.spans.clear();
  for (size_t k = 0; k < n; ++k) {
    b.lo[k] = q[k].t_min, b.hi[k] = q[k].t_max;
    b.live[k] = clip_box(im.field->bounds(), q[k].ray, b.lo[k], b.hi[k]);
  }
  for (size_t first = 0; first < n; first += kPacket) {
    const size_t last = std::min(n, first + kPacket);
    PacketBounds p;
    for (size_t k = first; k < last; ++k)
      if (b.live[k]) p.add(q[k].ray, b.lo[k], b.hi[k]);
    if (p.empty()) continue;
    b.candidates.clear();
    for (int i : im.all)
      if (may_hit(im.prims[size_t(i)].box, p)) b.candidates.push_back(i);
    for (size_t k = first; k < last; ++k) {
      b.begin[k] = b.end[k] = b.spans.size();
      if (b.live[k] && build_spans(im, b.candidates, q[k].ray, b.lo[k], b.hi[k], b.scratch, b.spans)) b.end[k] = b.spans.size();
    }
  }
}

// Lockstep rounds: every ray that wants F gets it from one values() call; then one samples()
// call for the normals of the refined hits.
void march_all(const Field& field, Batch& b) {
  while (!b.active.empty()) {
    b.points.resize(b.active.size());
    b.values.resize(b.active.size());
    for (size_t i = 0; i < b.active.size(); ++i) b.points[i] = b.marches[size_t(b.active[i])].point();
    field.values(b.points, b.values);
    size_t kept = 0;
    for (size_t i = 0; i < b.active.size(); ++i) {
      RayMarch& m = b.marches[size_t(b.active[i])];
      m.feed(b.values[i]);
      if (m.need() == RayMarch::Need::value) b.active[kept++] = b.active[i];
      else if (m.need() == RayMarch::Need::sample) b.sampling.push_back(b.active[i]);
    }
    b.active.resize(kept);
  }
  b.points.resize(b.sampling.size());
  b.samples.resize(b.sampling.size());
  for (size_t i = 0; i < b.sampling.size(); ++i) b.points[i] = b.marches[size_t(b.sampling[i])].point();
  field.samples(b.points, b.samples);
  for (size_t i = 0; i < b.sampling.size(); ++i) b.marches[size_t(b.sampling[i])].feed(b.samples[i]);
}

}  // namespace

}  // namespace raytrace_detail

using namespace raytrace_detail;

long long SurfaceIntersector::intersect(std::span<const RayQuery> queries, std::span<std::optional<RayHit>> out, bool any_hit,
                                        std::span<long long> evaluations) const {
  if (out.size() != queries.size() || (!evaluations.empty() && evaluations.size() != queries.size()))
    throw std::invalid_argument("SurfaceIntersector::intersect: one output (and count) per query");
  const Impl& im = *impl_;
  thread_local Batch b;
  build_all_spans(im, queries, b);
  b.marches.resize(queries.size());
  b.active.clear();
  b.sampling.clear();
  for (size_t k = 0; k < queries.size(); ++k)
    if (b.end[k] > b.begin[k]) {
      b.marches[k].start(im, queries[k].ray, b.lo[k], b.hi[k], std::span<const Span>(b.spans).subspan(b.begin[k], b.end[k] - b.begin[k]),
                         any_hit);
      b.active.push_back(int(k));
    }
  march_all(*im.field, b);
  long long total = 0;
  for (size_t k = 0; k < queries.size(); ++k) {
    const bool marched = b.end[k] > b.begin[k];
    out[k] = marched ? b.marches[k].hit() : std::nullopt;
    const long long e = marched ? b.marches[k].evaluations() : 0;
    if (!evaluations.empty()) evaluations[k] = e;
    total += e;
  }
  return total;
}

}  // namespace blobtex
