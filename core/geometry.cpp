#include "core/geometry.h"

#include <algorithm>
#include <limits>

namespace awm {

double wrap_angle(double a) {
  if (a > -kPi && a <= kPi) return a;
  a = std::fmod(a + kPi, 2.0 * kPi);
  if (a <= 0.0) a += 2.0 * kPi;
  return a - kPi;
}

Vec2 Vec2::normalized() const {
  const double n = norm();
  return n > 0.0 ? Vec2{x / n, y / n} : Vec2{0.0, 0.0};
}

Vec2 Vec2::rotated(double angle) const {
  const double c = std::cos(angle), s = std::sin(angle);
  return {c * x - s * y, s * x + c * y};
}

Pose2 Pose2::compose(const Pose2& other) const {
  const Vec2 p = transform(other.position());
  return {p, wrap_angle(heading + other.heading)};
}

Pose2 Pose2::inverse() const {
  const Vec2 p = -(position().rotated(-heading));
  return {p, wrap_angle(-heading)};
}

Pose2 Pose2::relative(const Pose2& other) const {
  return {inverse_transform(other.position()), wrap_angle(other.heading - heading)};
}

Vec2 Pose2::transform(const Vec2& local) const {
  return position() + local.rotated(heading);
}

Vec2 Pose2::inverse_transform(const Vec2& world) const {
  return (world - position()).rotated(-heading);
}

Polyline::Polyline(std::vector<Vec2> points) : points_(std::move(points)) {
  s_.resize(points_.size());
  double acc = 0.0;
  for (size_t i = 0; i < points_.size(); ++i) {
    if (i > 0) acc += (points_[i] - points_[i - 1]).norm();
    s_[i] = acc;
  }
  // Degenerate segments take the direction of the nearest one before them.
  seg_heading_.resize(points_.size() > 1 ? points_.size() - 1 : 0);
  for (size_t i = 0; i < seg_heading_.size(); ++i) {
    const Vec2 d = points_[i + 1] - points_[i];
    seg_heading_[i] = d.squared_norm() > 0.0 || i == 0 ? d.angle() : seg_heading_[i - 1];
  }
  const int segments = static_cast<int>(seg_heading_.size());
  if (segments > 4 * kChunk)
    for (int c = 0; c * kChunk < segments; ++c) chunk_boxes_.push_back(section_box(c * kChunk, std::min(segments, (c + 1) * kChunk) - 1));
}

int Polyline::segment_at(double s) const {
  const int n = static_cast<int>(points_.size());
  if (n < 2) return 0;
  auto it = std::upper_bound(s_.begin(), s_.end(), s);
  int seg = static_cast<int>(it - s_.begin()) - 1;
  return std::clamp(seg, 0, n - 2);
}

Vec2 Polyline::point_at(double s) const {
  if (points_.empty()) return {};
  if (points_.size() == 1) return points_[0];
  s = std::clamp(s, 0.0, length());
  const int i = segment_at(s);
  const double len = s_[i + 1] - s_[i];
  const double t = len > 0.0 ? (s - s_[i]) / len : 0.0;
  return points_[i] + (points_[i + 1] - points_[i]) * t;
}

double Polyline::segment_heading(int i) const { return seg_heading_[i]; }

double Polyline::heading_at(double s) const {
  const int n = static_cast<int>(points_.size());
  if (n < 2) return 0.0;
  s = std::clamp(s, 0.0, length());
  const int i = segment_at(s);
  // Interpolate between segment midpoints so the heading is continuous.
  const double mid = 0.5 * (s_[i] + s_[i + 1]);
  const int j = s < mid ? i - 1 : i + 1;
  if (j < 0 || j > n - 2) return segment_heading(i);
  const double mid_j = 0.5 * (s_[j] + s_[j + 1]);
  const double span = std::abs(mid_j - mid);
  if (span <= 0.0) return segment_heading(i);
  const double hi = segment_heading(i);
  const double t = std::abs(s - mid) / span;
  return wrap_angle(hi + t * wrap_angle(segment_heading(j) - hi));
}

Pose2 Polyline::pose_at(double s, double lateral) const {
  const double h = heading_at(s);
  Vec2 p = point_at(s);
  if (lateral != 0.0) p += unit_from_angle(h).perp() * lateral;
  return {p, h};
}

PolylineProjection Polyline::project(const Vec2& p) const {
  if (chunk_boxes_.empty()) return project(p, 0, static_cast<int>(points_.size()) - 2);
  // An upper bound from the chunk whose box is nearest, then the chunks in
  // order, skipping those whose box is farther than it: the same closest
  // segment (the first of equals) as scanning every segment.
  const int chunks = static_cast<int>(chunk_boxes_.size()), segments = static_cast<int>(points_.size()) - 1;
  std::vector<double> box_d2(chunks);
  int nearest = 0;
  for (int c = 0; c < chunks; ++c) {
    box_d2[c] = chunk_boxes_[c].squared_distance(p);
    if (box_d2[c] < box_d2[nearest]) nearest = c;
  }
  double bound = std::numeric_limits<double>::infinity(), unused_t = 0.0;
  int unused_segment = 0;
  scan(p, nearest * kChunk, std::min(segments, (nearest + 1) * kChunk) - 1, &bound, &unused_segment, &unused_t);
  bound = bound * (1.0 + 1e-9) + 1e-12;
  double best_d2 = std::numeric_limits<double>::infinity(), best_t = 0.0;
  int best_segment = 0;
  for (int c = 0; c < chunks; ++c)
    if (box_d2[c] <= bound)
      scan(p, c * kChunk, std::min(segments, (c + 1) * kChunk) - 1, &best_d2, &best_segment, &best_t);
  return projection_on(p, best_segment, best_t, best_d2);
}

PolylineProjection Polyline::projection_on(const Vec2& p, int segment, double t, double d2) const {
  PolylineProjection best;
  best.segment = segment;
  best.s = s_[segment] + t * (s_[segment + 1] - s_[segment]);
  const double side = (points_[segment + 1] - points_[segment]).cross(p - points_[segment]);
  best.distance = std::sqrt(d2);
  best.lateral = side >= 0.0 ? best.distance : -best.distance;
  return best;
}

PolylineProjection Polyline::project(const Vec2& p, const std::vector<int>& segments) const {
  PolylineProjection best;
  double best_d2 = std::numeric_limits<double>::infinity(), best_t = 0.0;
  for (int i : segments) scan(p, i, i, &best_d2, &best.segment, &best_t);
  if (segments.empty() || points_.size() < 2) return best;
  return projection_on(p, best.segment, best_t, best_d2);
}

void Polyline::scan(const Vec2& p, int first, int last, double* best_d2, int* best_segment, double* best_t) const {
  for (int i = first; i <= last; ++i) {
    const Vec2 a = points_[i];
    const Vec2 ab = points_[i + 1] - a;
    const double len2 = ab.squared_norm();
    double t = len2 > 0.0 ? (p - a).dot(ab) / len2 : 0.0;
    t = std::clamp(t, 0.0, 1.0);
    const Vec2 q = a + ab * t;
    const double d2 = (p - q).squared_norm();
    if (d2 < *best_d2) {
      *best_d2 = d2;
      *best_segment = i;
      *best_t = t;
    }
  }
}

PolylineProjection Polyline::project(const Vec2& p, int first, int last) const {
  PolylineProjection best;
  const int n = static_cast<int>(points_.size());
  if (n == 0) return best;
  if (n == 1) {
    best.distance = (p - points_[0]).norm();
    return best;
  }
  first = std::clamp(first, 0, n - 2);
  last = std::clamp(last, first, n - 2);
  double best_d2 = std::numeric_limits<double>::infinity(), best_t = 0.0;
  scan(p, first, last, &best_d2, &best.segment, &best_t);
  return projection_on(p, best.segment, best_t, best_d2);
}

Box2 Polyline::section_box(int first, int last) const {
  Box2 box;
  const int n = static_cast<int>(points_.size());
  for (int i = std::max(0, first); i <= last + 1 && i < n; ++i) box.add(points_[i]);
  return box;
}

Polyline Polyline::resampled(double spacing) const {
  if (points_.size() < 2 || spacing <= 0.0) return *this;
  const double len = length();
  const int n = std::max(1, static_cast<int>(std::ceil(len / spacing - 1e-9)));
  std::vector<Vec2> out;
  out.reserve(n + 1);
  for (int i = 0; i <= n; ++i) out.push_back(point_at(len * i / n));
  return Polyline(std::move(out));
}

Polyline Polyline::offset(double lateral) const {
  const size_t n = points_.size();
  if (n < 2) return *this;
  std::vector<Vec2> out(n);
  for (size_t i = 0; i < n; ++i) {
    Vec2 dir;
    if (i == 0) dir = points_[1] - points_[0];
    else if (i + 1 == n) dir = points_[n - 1] - points_[n - 2];
    else dir = (points_[i] - points_[i - 1]).normalized() + (points_[i + 1] - points_[i]).normalized();
    out[i] = points_[i] + dir.normalized().perp() * lateral;
  }
  return Polyline(std::move(out));
}

double Polyline::curvature_at(double s, double ds) const {
  const double a = std::max(0.0, s - ds), b = std::min(length(), s + ds);
  if (b - a <= 0.0) return 0.0;
  return wrap_angle(heading_at(b) - heading_at(a)) / (b - a);
}

void OrientedBox::corners(Vec2 out[4]) const {
  const Vec2 f = unit_from_angle(heading) * (0.5 * length);
  const Vec2 l = unit_from_angle(heading).perp() * (0.5 * width);
  out[0] = center + f + l;
  out[1] = center - f + l;
  out[2] = center - f - l;
  out[3] = center + f - l;
}

bool OrientedBox::contains(const Vec2& p) const {
  const Vec2 l = Pose2(center, heading).inverse_transform(p);
  return std::abs(l.x) <= 0.5 * length && std::abs(l.y) <= 0.5 * width;
}

bool segment_hits_box(const Vec2& a, const Vec2& b, const OrientedBox& box) {
  if (box.contains(a) || box.contains(b)) return true;
  Vec2 c[4];
  box.corners(c);
  for (int i = 0; i < 4; ++i)
    if (segments_intersect(a, b, c[i], c[(i + 1) % 4])) return true;
  return false;
}

namespace {

// Projects the corners onto `axis` and returns [min, max].
inline void project_corners(const Vec2 c[4], const Vec2& axis, double* lo, double* hi) {
  *lo = *hi = c[0].dot(axis);
  for (int i = 1; i < 4; ++i) {
    const double v = c[i].dot(axis);
    *lo = std::min(*lo, v);
    *hi = std::max(*hi, v);
  }
}

}  // namespace

bool boxes_overlap(const OrientedBox& a, const OrientedBox& b) {
  const double r = a.radius() + b.radius();
  if ((a.center - b.center).squared_norm() > r * r) return false;
  Vec2 ca[4], cb[4];
  a.corners(ca);
  b.corners(cb);
  const Vec2 axes[4] = {unit_from_angle(a.heading), unit_from_angle(a.heading).perp(),
                        unit_from_angle(b.heading), unit_from_angle(b.heading).perp()};
  for (const Vec2& axis : axes) {
    double alo, ahi, blo, bhi;
    project_corners(ca, axis, &alo, &ahi);
    project_corners(cb, axis, &blo, &bhi);
    if (ahi < blo || bhi < alo) return false;
  }
  return true;
}

double box_distance(const OrientedBox& a, const OrientedBox& b) {
  if (boxes_overlap(a, b)) return 0.0;
  Vec2 ca[4], cb[4];
  a.corners(ca);
  b.corners(cb);
  double best = std::numeric_limits<double>::infinity();
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) {
      best = std::min(best, point_segment_distance(ca[i], cb[j], cb[(j + 1) % 4]));
      best = std::min(best, point_segment_distance(cb[i], ca[j], ca[(j + 1) % 4]));
    }
  }
  return best;
}

double point_segment_distance(const Vec2& p, const Vec2& a, const Vec2& b) {
  const Vec2 ab = b - a;
  const double len2 = ab.squared_norm();
  const double t = len2 > 0.0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (p - (a + ab * t)).norm();
}

bool segment_intersection(const Vec2& a, const Vec2& b, const Vec2& c, const Vec2& d,
                          double* t, double* u) {
  const Vec2 r = b - a, s = d - c;
  const double denom = r.cross(s);
  if (std::abs(denom) < 1e-12) return false;
  const Vec2 ac = c - a;
  const double tt = ac.cross(s) / denom;
  const double uu = ac.cross(r) / denom;
  if (tt < 0.0 || tt > 1.0 || uu < 0.0 || uu > 1.0) return false;
  if (t) *t = tt;
  if (u) *u = uu;
  return true;
}

bool segments_intersect(const Vec2& a, const Vec2& b, const Vec2& c, const Vec2& d) {
  auto orient = [](const Vec2& p, const Vec2& q, const Vec2& r) {
    const double v = (q - p).cross(r - p);
    return (v > 0.0) - (v < 0.0);
  };
  auto on_segment = [](const Vec2& p, const Vec2& q, const Vec2& r) {
    return std::min(p.x, r.x) <= q.x && q.x <= std::max(p.x, r.x) &&
           std::min(p.y, r.y) <= q.y && q.y <= std::max(p.y, r.y);
  };
  const int o1 = orient(a, b, c), o2 = orient(a, b, d);
  const int o3 = orient(c, d, a), o4 = orient(c, d, b);
  if (o1 != o2 && o3 != o4) return true;
  if (o1 == 0 && on_segment(a, c, b)) return true;
  if (o2 == 0 && on_segment(a, d, b)) return true;
  if (o3 == 0 && on_segment(c, a, d)) return true;
  if (o4 == 0 && on_segment(c, b, d)) return true;
  return false;
}

bool point_in_polygon(const Vec2& p, const std::vector<Vec2>& poly) {
  bool inside = false;
  const size_t n = poly.size();
  for (size_t i = 0, j = n - 1; i < n; j = i++) {
    const Vec2& a = poly[i];
    const Vec2& b = poly[j];
    if ((a.y > p.y) != (b.y > p.y)) {
      const double x = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
      if (p.x < x) inside = !inside;
    }
  }
  return inside;
}

double point_polygon_boundary_distance(const Vec2& p, const std::vector<Vec2>& poly) {
  double best = std::numeric_limits<double>::infinity();
  const size_t n = poly.size();
  for (size_t i = 0; i < n; ++i) best = std::min(best, point_segment_distance(p, poly[i], poly[(i + 1) % n]));
  return best;
}

double polygon_signed_area(const std::vector<Vec2>& poly) {
  double a = 0.0;
  const size_t n = poly.size();
  for (size_t i = 0; i < n; ++i) a += poly[i].cross(poly[(i + 1) % n]);
  return 0.5 * a;
}

}  // namespace awm
