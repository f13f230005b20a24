#include <gtest/gtest.h>

#include "core/geometry.h"
#include "scenario/map_builder.h"
#include "core/random.h"

namespace awm {
namespace {

TEST(WrapAngle, MapsIntoHalfOpenInterval) {
  EXPECT_DOUBLE_EQ(wrap_angle(0.0), 0.0);
  EXPECT_DOUBLE_EQ(wrap_angle(kPi), kPi);
  EXPECT_DOUBLE_EQ(wrap_angle(-kPi), kPi);
  EXPECT_NEAR(wrap_angle(3 * kPi), kPi, 1e-12);
  EXPECT_NEAR(wrap_angle(-0.5 * kPi - 4 * kPi), -0.5 * kPi, 1e-12);
  EXPECT_NEAR(wrap_angle(7.0), 7.0 - 2 * kPi, 1e-12);
}

TEST(Pose2, ComposeInverseAndRelative) {
  const Pose2 a(1.0, 2.0, kPi / 2);
  const Pose2 b(3.0, 0.0, kPi / 4);
  const Pose2 ab = a.compose(b);
  // b's origin (3, 0) in a's frame is 3 m along a's heading (+y).
  EXPECT_NEAR(ab.x, 1.0, 1e-12);
  EXPECT_NEAR(ab.y, 5.0, 1e-12);
  EXPECT_NEAR(ab.heading, 3 * kPi / 4, 1e-12);
  const Pose2 back = a.relative(ab);
  EXPECT_NEAR(back.x, b.x, 1e-12);
  EXPECT_NEAR(back.y, b.y, 1e-12);
  EXPECT_NEAR(back.heading, b.heading, 1e-12);
  const Pose2 id = a.compose(a.inverse());
  EXPECT_NEAR(id.x, 0.0, 1e-12);
  EXPECT_NEAR(id.y, 0.0, 1e-12);
  EXPECT_NEAR(id.heading, 0.0, 1e-12);
  const Vec2 p = a.transform({1.0, 0.0});
  EXPECT_NEAR(p.x, 1.0, 1e-12);
  EXPECT_NEAR(p.y, 3.0, 1e-12);
  const Vec2 q = a.inverse_transform(p);
  EXPECT_NEAR(q.x, 1.0, 1e-12);
  EXPECT_NEAR(q.y, 0.0, 1e-12);
}

TEST(Polyline, ArcLengthPointAndHeading) {
  const Polyline line({{0, 0}, {3, 0}, {3, 4}});
  EXPECT_DOUBLE_EQ(line.length(), 7.0);
  EXPECT_EQ(line.arc_lengths(), (std::vector<double>{0.0, 3.0, 7.0}));
  EXPECT_EQ(line.point_at(1.5), Vec2(1.5, 0.0));
  EXPECT_EQ(line.point_at(5.0), Vec2(3.0, 2.0));
  EXPECT_EQ(line.point_at(-1.0), Vec2(0.0, 0.0));
  EXPECT_EQ(line.point_at(99.0), Vec2(3.0, 4.0));
  // Headings: segment directions at segment midpoints, interpolated between.
  EXPECT_DOUBLE_EQ(line.heading_at(1.5), 0.0);
  EXPECT_DOUBLE_EQ(line.heading_at(5.0), kPi / 2);
  // At the corner (s = 3): 2 m from the second midpoint, 1.5 m from the first.
  EXPECT_NEAR(line.heading_at(3.0), (kPi / 2) * (1.5 / 3.5), 1e-12);
}

TEST(Polyline, ProjectionSignedLateral) {
  const Polyline line({{0, 0}, {10, 0}});
  const PolylineProjection left = line.project({4.0, 2.0});
  EXPECT_DOUBLE_EQ(left.s, 4.0);
  EXPECT_DOUBLE_EQ(left.lateral, 2.0);
  EXPECT_DOUBLE_EQ(left.distance, 2.0);
  const PolylineProjection right = line.project({7.0, -1.5});
  EXPECT_DOUBLE_EQ(right.lateral, -1.5);
  const PolylineProjection beyond = line.project({13.0, 4.0});
  EXPECT_DOUBLE_EQ(beyond.s, 10.0);
  EXPECT_DOUBLE_EQ(beyond.distance, 5.0);
  const Polyline bent({{0, 0}, {10, 0}, {10, 10}});
  const PolylineProjection pr = bent.project({12.0, 6.0}, 1, 1);
  EXPECT_EQ(pr.segment, 1);
  EXPECT_DOUBLE_EQ(pr.s, 16.0);
  EXPECT_DOUBLE_EQ(pr.lateral, -2.0);
}

TEST(Polyline, ResampleAndOffset) {
  const Polyline line({{0, 0}, {10, 0}});
  const Polyline r = line.resampled(3.0);
  ASSERT_EQ(r.size(), 5u);  // ceil(10 / 3) = 4 segments of 2.5 m
  EXPECT_DOUBLE_EQ(r.points()[1].x, 2.5);
  EXPECT_DOUBLE_EQ(r.length(), 10.0);
  const Polyline o = line.offset(1.5);
  EXPECT_EQ(o.points()[0], Vec2(0.0, 1.5));
  EXPECT_EQ(o.points()[1], Vec2(10.0, 1.5));
}

TEST(Polyline, ClothoidCurvatureAndHeading) {
  // 40 m straight, 20 m ramp, 50 m arc of radius 50 m, ramp, 30 m straight.
  const Polyline road = clothoid_road({0, 0}, 0.0, 40.0, 20.0, 1.0 / 50.0, 50.0, 30.0, 1.0);
  EXPECT_NEAR(road.length(), 160.0, 1e-2);  // chords are a little shorter than the arc
  // Total turn: 50 m of arc at 1/50 plus two ramps of average 1/100 over 20 m.
  EXPECT_NEAR(road.heading_at(159.0), 50.0 / 50.0 + 2 * 20.0 / 100.0, 1e-3);
  EXPECT_NEAR(road.curvature_at(85.0, 2.0), 1.0 / 50.0, 1e-3);
  EXPECT_NEAR(road.curvature_at(20.0, 2.0), 0.0, 1e-9);
}

TEST(OrientedBox, OverlapAndDistance) {
  const OrientedBox a{{0, 0}, 0.0, 4.0, 2.0};
  EXPECT_TRUE(boxes_overlap(a, {{3.9, 0}, 0.0, 4.0, 2.0}));
  EXPECT_FALSE(boxes_overlap(a, {{4.1, 0}, 0.0, 4.0, 2.0}));
  EXPECT_NEAR(box_distance(a, {{5.0, 0}, 0.0, 4.0, 2.0}), 1.0, 1e-12);
  EXPECT_NEAR(box_distance(a, {{0.0, 3.0}, 0.0, 4.0, 2.0}), 1.0, 1e-12);
  // Rotated 45 degrees: the corner reaches sqrt(2) * 1 = 1.414 from the centre.
  const OrientedBox diamond{{0, 2.0 + 1.0}, kPi / 4, 2.0, 2.0};
  EXPECT_NEAR(box_distance(a, diamond), 2.0 - std::sqrt(2.0), 1e-12);
  EXPECT_FALSE(boxes_overlap(a, diamond));
  const OrientedBox touching{{0, 1.0 + std::sqrt(2.0) - 1e-9}, kPi / 4, 2.0, 2.0};
  EXPECT_TRUE(boxes_overlap(a, touching));
  EXPECT_DOUBLE_EQ(box_distance(a, a), 0.0);
  Vec2 c[4];
  a.corners(c);
  EXPECT_EQ(c[0], Vec2(2.0, 1.0));
  EXPECT_EQ(c[2], Vec2(-2.0, -1.0));
}

TEST(OrientedBox, SeparatingAxisMatchesSampling) {
  // Naive reference: any sampled point of one box inside the other.
  Rng rng(3);
  auto inside = [](const OrientedBox& b, const Vec2& p) {
    const Vec2 l = Pose2(b.center, b.heading).inverse_transform(p);
    return std::abs(l.x) <= 0.5 * b.length && std::abs(l.y) <= 0.5 * b.width;
  };
  int agree = 0;
  for (int k = 0; k < 300; ++k) {
    const OrientedBox a{{rng.uniform(-3, 3), rng.uniform(-3, 3)}, rng.uniform(-kPi, kPi), rng.uniform(1, 5), rng.uniform(0.5, 2)};
    const OrientedBox b{{rng.uniform(-3, 3), rng.uniform(-3, 3)}, rng.uniform(-kPi, kPi), rng.uniform(1, 5), rng.uniform(0.5, 2)};
    bool sampled = false;
    for (int i = 0; i <= 40 && !sampled; ++i)
      for (int j = 0; j <= 40 && !sampled; ++j) {
        const Vec2 p = Pose2(a.center, a.heading).transform({(i / 40.0 - 0.5) * a.length, (j / 40.0 - 0.5) * a.width});
        sampled = inside(b, p);
      }
    for (int i = 0; i <= 40 && !sampled; ++i)
      for (int j = 0; j <= 40 && !sampled; ++j) {
        const Vec2 p = Pose2(b.center, b.heading).transform({(i / 40.0 - 0.5) * b.length, (j / 40.0 - 0.5) * b.width});
        sampled = inside(a, p);
      }
    const bool sat = boxes_overlap(a, b);
    // Sampling can miss a sliver of overlap, never invent one.
    if (sampled) {
      EXPECT_TRUE(sat);
    }
    if (!sat) {
      EXPECT_GT(box_distance(a, b), 0.0);
    }
    agree += sampled == sat;
  }
  EXPECT_GE(agree, 295);
}

TEST(Polygon, ContainmentAreaAndHull) {
  const std::vector<Vec2> square{{0, 0}, {2, 0}, {2, 2}, {0, 2}};
  EXPECT_TRUE(point_in_polygon({1, 1}, square));
  EXPECT_FALSE(point_in_polygon({3, 1}, square));
  EXPECT_DOUBLE_EQ(polygon_signed_area(square), 4.0);
  EXPECT_DOUBLE_EQ(point_polygon_boundary_distance({1, 1.5}, square), 0.5);
  const std::vector<Vec2> hull = convex_hull({{0, 0}, {2, 0}, {1, 1}, {2, 2}, {0, 2}, {1, 0}});
  EXPECT_EQ(hull.size(), 4u);
  EXPECT_DOUBLE_EQ(polygon_signed_area(hull), 4.0);
}

TEST(Segments, Intersection) {
  double t = 0, u = 0;
  EXPECT_TRUE(segment_intersection({0, 0}, {4, 0}, {1, -1}, {1, 3}, &t, &u));
  EXPECT_DOUBLE_EQ(t, 0.25);
  EXPECT_DOUBLE_EQ(u, 0.25);
  EXPECT_FALSE(segment_intersection({0, 0}, {4, 0}, {0, 1}, {4, 1}, &t, &u));
  EXPECT_TRUE(segments_intersect({0, 0}, {4, 0}, {4, 0}, {5, 5}));
  EXPECT_DOUBLE_EQ(point_segment_distance({2, 3}, {0, 0}, {4, 0}), 3.0);
  EXPECT_DOUBLE_EQ(point_segment_distance({-3, 4}, {0, 0}, {4, 0}), 5.0);
}

TEST(Rng, DeterministicAndInRange) {
  Rng a(42), b(42), c(43);
  bool differs = false;
  for (int i = 0; i < 100; ++i) {
    const double x = a.uniform();
    EXPECT_EQ(x, b.uniform());
    differs = differs || x != c.uniform();
    EXPECT_GE(x, 0.0);
    EXPECT_LT(x, 1.0);
    const int k = a.uniform_int(2, 5);
    b.uniform_int(2, 5);
    EXPECT_GE(k, 2);
    EXPECT_LE(k, 5);
  }
  EXPECT_TRUE(differs);
  EXPECT_NE(derive_seed(1, 0), derive_seed(1, 1));
  EXPECT_NE(derive_seed(1, 0), derive_seed(2, 0));
}

}  // namespace
}  // namespace awm

namespace awm {
namespace {

TEST(Polyline, SectionBoxBoundsTheSegmentsAndSeparatesFarPoints) {
  const Polyline line({{0, 0}, {10, 0}, {10, 10}, {20, 10}, {20, 30}});
  const Box2 box = line.section_box(1, 2);  // (10, 0) -> (10, 10) -> (20, 10)
  EXPECT_EQ(box.lo.x, 10.0);
  EXPECT_EQ(box.lo.y, 0.0);
  EXPECT_EQ(box.hi.x, 20.0);
  EXPECT_EQ(box.hi.y, 10.0);
  EXPECT_EQ(line.section_box(3, 7).hi.y, 30.0);  // clamped to the last vertex
  EXPECT_FALSE(box.farther_than({9.0, 5.0}, 1.0));
  EXPECT_TRUE(box.farther_than({8.9, 5.0}, 1.0));
  EXPECT_TRUE(box.farther_than({15.0, 11.5}, 1.0));
  // Whatever is farther than the margin from the box is farther than it from
  // every segment of the section.
  for (const Vec2 p : {Vec2(8.9, 5.0), Vec2(15.0, 11.5), Vec2(25.0, -3.0)})
    EXPECT_GT(line.project(p, 1, 2).distance, 1.0);
  EXPECT_TRUE(Box2{}.farther_than({0.0, 0.0}, 1e9));  // an empty box holds nothing
}

}  // namespace
}  // namespace awm
