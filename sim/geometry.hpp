// Small vector types and the plane geometry the scenarios and metrics need.
// Units: metres and radians; world frame x/y horizontal, z up, yaw
// counter-clockwise from +x.
#pragma once

#include <cmath>
#include <numbers>
#include <vector>

namespace crowddrone::sim {

struct Vec2 {
  double x = 0, y = 0;
  friend Vec2 operator+(Vec2 a, Vec2 b) { return {a.x + b.x, a.y + b.y}; }
  friend Vec2 operator-(Vec2 a, Vec2 b) { return {a.x - b.x, a.y - b.y}; }
  friend Vec2 operator*(double k, Vec2 a) { return {k * a.x, k * a.y}; }
  friend bool operator==(Vec2, Vec2) = default;
};

struct Vec3 {
  double x = 0, y = 0, z = 0;
  Vec2 xy() const { return {x, y}; }
  friend bool operator==(Vec3, Vec3) = default;
};

inline double dot(Vec2 a, Vec2 b) { return a.x * b.x + a.y * b.y; }
inline double cross(Vec2 a, Vec2 b) { return a.x * b.y - a.y * b.x; }
inline double norm(Vec2 a) { return std::hypot(a.x, a.y); }

/// An angle wrapped to (-pi, pi].
inline double wrap_angle(double a) {
  a = std::remainder(a, 2 * std::numbers::pi);
  return a <= -std::numbers::pi ? a + 2 * std::numbers::pi : a;
}

/// An axis-aligned rectangle [x0, x1] x [y0, y1].
struct Rect {
  double x0 = 0, x1 = 0, y0 = 0, y1 = 0;
  bool contains(Vec2 p) const { return p.x >= x0 && p.x <= x1 && p.y >= y0 && p.y <= y1; }
};

/// An axis-aligned box: centre and full size.
struct Box {
  Vec3 centre;
  Vec3 size;
};

/// Distance from p to the segment [a, b], and the parameter in [0, 1] of the nearest point.
inline double distance_to_segment(Vec2 p, Vec2 a, Vec2 b, double* along = nullptr) {
  const Vec2 ab = b - a;
  const double len2 = dot(ab, ab);
  double s = len2 > 0 ? dot(p - a, ab) / len2 : 0.0;
  s = std::fmax(0.0, std::fmin(1.0, s));
  if (along != nullptr) *along = s;
  return norm(p - (a + s * ab));
}

/// Distance from p to a polyline; a closed one joins its last point to its first.
double distance_to_polyline(Vec2 p, const std::vector<Vec2>& points, bool closed);

}  // namespace crowddrone::sim
