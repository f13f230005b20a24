// Plain-C++ planar geometry used by the scene model, the scenario generator
// and the simulator: vectors, SE(2) poses, polylines with arc length and
// projection, oriented boxes with overlap and distance. No torch, no Eigen:
// these are hot-path helpers that must compile and run fast.
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace awm {

constexpr double kPi = 3.14159265358979323846;

/// Wraps an angle to (-pi, pi].
double wrap_angle(double a);

struct Vec2 {
  double x = 0.0;
  double y = 0.0;

  Vec2() = default;
  Vec2(double x_, double y_) : x(x_), y(y_) {}

  Vec2 operator+(const Vec2& o) const { return {x + o.x, y + o.y}; }
  Vec2 operator-(const Vec2& o) const { return {x - o.x, y - o.y}; }
  Vec2 operator*(double k) const { return {x * k, y * k}; }
  Vec2 operator/(double k) const { return {x / k, y / k}; }
  Vec2 operator-() const { return {-x, -y}; }
  Vec2& operator+=(const Vec2& o) { x += o.x; y += o.y; return *this; }
  Vec2& operator-=(const Vec2& o) { x -= o.x; y -= o.y; return *this; }
  bool operator==(const Vec2& o) const { return x == o.x && y == o.y; }

  double dot(const Vec2& o) const { return x * o.x + y * o.y; }
  /// z-component of the 3-D cross product; > 0 when `o` is to the left.
  double cross(const Vec2& o) const { return x * o.y - y * o.x; }
  double norm() const { return std::sqrt(x * x + y * y); }
  double squared_norm() const { return x * x + y * y; }
  Vec2 normalized() const;
  /// Rotated by +90 degrees (the left normal of a direction).
  Vec2 perp() const { return {-y, x}; }
  Vec2 rotated(double angle) const;
  double angle() const { return std::atan2(y, x); }
};

inline Vec2 operator*(double k, const Vec2& v) { return v * k; }
inline Vec2 unit_from_angle(double a) { return {std::cos(a), std::sin(a)}; }

/// A rigid transform in SE(2): rotation by `heading`, then translation.
struct Pose2 {
  double x = 0.0;
  double y = 0.0;
  double heading = 0.0;

  Pose2() = default;
  Pose2(double x_, double y_, double h_) : x(x_), y(y_), heading(h_) {}
  Pose2(const Vec2& p, double h_) : x(p.x), y(p.y), heading(h_) {}

  Vec2 position() const { return {x, y}; }
  /// this * other: `other` expressed in this pose's frame, mapped to the world.
  Pose2 compose(const Pose2& other) const;
  Pose2 inverse() const;
  /// this^-1 * other: `other` expressed in this pose's frame.
  Pose2 relative(const Pose2& other) const;
  /// Local point -> world point.
  Vec2 transform(const Vec2& local) const;
  /// World point -> local point.
  Vec2 inverse_transform(const Vec2& world) const;
};

/// An axis-aligned box [lo, hi]; empty until a point is added.
struct Box2 {
  Vec2 lo{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity()};
  Vec2 hi{-std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};

  void add(const Vec2& p) {
    lo = {std::min(lo.x, p.x), std::min(lo.y, p.y)};
    hi = {std::max(hi.x, p.x), std::max(hi.y, p.y)};
  }
  /// True when `p` lies more than `margin` outside the box along x or y,
  /// so farther than `margin` from everything inside it.
  bool farther_than(const Vec2& p, double margin) const {
    return p.x < lo.x - margin || p.x > hi.x + margin || p.y < lo.y - margin || p.y > hi.y + margin;
  }
  /// Squared distance from `p` to the box (0 inside).
  double squared_distance(const Vec2& p) const {
    const double dx = std::max({lo.x - p.x, 0.0, p.x - hi.x}), dy = std::max({lo.y - p.y, 0.0, p.y - hi.y});
    return dx * dx + dy * dy;
  }
};

/// Result of projecting a point onto a polyline.
struct PolylineProjection {
  double s = 0.0;        ///< arc length of the closest point
  double lateral = 0.0;  ///< signed offset, > 0 left of the direction of travel
  double distance = 0.0; ///< unsigned distance to the closest point
  int segment = 0;       ///< index of the segment holding the closest point
};

/// An open polyline with cumulative arc length. Needs >= 2 distinct points
/// for the arc-length queries to be meaningful.
class Polyline {
 public:
  Polyline() = default;
  explicit Polyline(std::vector<Vec2> points);

  const std::vector<Vec2>& points() const { return points_; }
  size_t size() const { return points_.size(); }
  bool empty() const { return points_.empty(); }
  double length() const { return s_.empty() ? 0.0 : s_.back(); }
  /// Cumulative arc length at each vertex, [size()].
  const std::vector<double>& arc_lengths() const { return s_; }

  /// Point at arc length s (clamped to [0, length]).
  Vec2 point_at(double s) const;
  /// Direction of travel (radians) at arc length s (clamped), interpolated
  /// between segment midpoints so that it is continuous along the line.
  double heading_at(double s) const;
  /// Direction of segment i (the nearest non-degenerate one before it).
  double segment_heading(int i) const;
  /// Pose at arc length s, displaced by `lateral` metres to the left.
  Pose2 pose_at(double s, double lateral = 0.0) const;
  /// Closest point on the polyline.
  PolylineProjection project(const Vec2& p) const;
  /// Same, but only searches segments [first_segment, last_segment]; use it
  /// with the previous segment as a warm start to keep projection O(1).
  PolylineProjection project(const Vec2& p, int first_segment, int last_segment) const;
  /// Same over the given segments only (ascending): the full projection
  /// whenever they include every segment as close as the closest one.
  PolylineProjection project(const Vec2& p, const std::vector<int>& segments) const;
  /// The bounding box of segments [first_segment, last_segment] (their
  /// vertices, clamped to the line): a point farther than d from it is
  /// farther than d from every point project() over those segments sees.
  Box2 section_box(int first_segment, int last_segment) const;
  /// Points every `spacing` metres (both ends kept).
  Polyline resampled(double spacing) const;
  /// The polyline displaced by `lateral` metres to the left (per-vertex normals).
  Polyline offset(double lateral) const;
  /// Signed curvature (1/m) at arc length s, from the heading change over +-ds.
  double curvature_at(double s, double ds = 1.0) const;
  /// Index of the segment holding arc length s (clamped).
  int segment_at(double s) const;

 private:
  std::vector<Vec2> points_;
  std::vector<double> s_;
  std::vector<double> seg_heading_;  ///< direction of each segment, [size() - 1]
  /// Long lines: bounding boxes of kChunk consecutive segments, so that a
  /// projection skips the chunks that cannot hold the closest point.
  static constexpr int kChunk = 16;
  std::vector<Box2> chunk_boxes_;
  void scan(const Vec2& p, int first, int last, double* best_d2, int* best_segment, double* best_t) const;
  /// The projection of p at fraction t of `segment`, squared distance d2 (what scan found).
  PolylineProjection projection_on(const Vec2& p, int segment, double t, double d2) const;
};

/// A rectangle of `length` x `width` centred at `center`, rotated by `heading`.
struct OrientedBox {
  Vec2 center;
  double heading = 0.0;
  double length = 0.0;
  double width = 0.0;

  /// Corners counter-clockwise from front-left: FL, RL, RR, FR.
  void corners(Vec2 out[4]) const;
  /// Radius of the circumscribed circle.
  double radius() const { return 0.5 * std::sqrt(length * length + width * width); }
  /// True when p is inside or on the boundary.
  bool contains(const Vec2& p) const;
};

/// True when the segment [a, b] touches the box (an end inside, or crossing an edge).
bool segment_hits_box(const Vec2& a, const Vec2& b, const OrientedBox& box);

/// Separating-axis test: true when the boxes share interior or boundary.
bool boxes_overlap(const OrientedBox& a, const OrientedBox& b);
/// Euclidean distance between the boxes; 0 when they overlap.
double box_distance(const OrientedBox& a, const OrientedBox& b);

/// Distance from p to the segment [a, b].
double point_segment_distance(const Vec2& p, const Vec2& a, const Vec2& b);
/// True when segments [a, b] and [c, d] intersect (touching counts).
bool segments_intersect(const Vec2& a, const Vec2& b, const Vec2& c, const Vec2& d);
/// Intersection parameters along two segments, if they cross; returns false
/// when parallel or disjoint. t, u in [0, 1].
bool segment_intersection(const Vec2& a, const Vec2& b, const Vec2& c, const Vec2& d,
                          double* t, double* u);
/// Even-odd rule; points on the boundary may go either way.
bool point_in_polygon(const Vec2& p, const std::vector<Vec2>& polygon);
/// Distance from p to the polygon boundary (0 inside is NOT implied).
double point_polygon_boundary_distance(const Vec2& p, const std::vector<Vec2>& polygon);
/// Signed area, > 0 for counter-clockwise vertex order.
double polygon_signed_area(const std::vector<Vec2>& polygon);

}  // namespace awm
