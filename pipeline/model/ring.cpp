#include "pipeline/model/ring.hpp"

#include <cmath>
#include <cstdio>
#include <numeric>
#include <string>

#include "pipeline/types/error.hpp"

namespace binpick {

void validate_ring(const RingParams& p) {
  const std::string where = "ring";
  auto mm = [](double v) {  // %g: a huge or tiny value stays readable
    char buf[32];
    std::snprintf(buf, sizeof(buf), "%g", v);
    return std::string(buf);
  };
  auto positive = [&](double v, const char* name) {
    if (!(v > 0) || !std::isfinite(v))
      throw make_error(where, std::string(name) + " must be a positive size in mm, got " + mm(v), "Give a value > 0");
  };
  positive(p.outer_mm, "--outer-mm");
  positive(p.inner_mm, "--inner-mm");
  positive(p.height_mm, "--height-mm");
  if (p.outer_mm > 10000 || p.inner_mm > 10000 || p.height_mm > 10000)
    throw make_error(where, "ring is absurdly large (over 10 m)", "Sizes are in millimetres");
  if (p.inner_mm >= p.outer_mm)
    throw make_error(where, "--inner-mm (" + mm(p.inner_mm) + ") must be smaller than --outer-mm (" +
                                mm(p.outer_mm) + ")",
                     "A ring needs material between the hole and the outside");
  if (p.sides < 0 || p.sides == 1 || p.sides == 2 || p.sides > 64)
    throw make_error(where, "--sides must be 0 (round) or 3..64, got " + std::to_string(p.sides), "");
  if (p.segments < 0 || p.segments > 4096)
    throw make_error(where, "--segments must be 0 (auto) or 1..4096, got " + std::to_string(p.segments), "");
}

int ring_segments(const RingParams& p) {
  const int step = p.sides == 0 ? 4 : std::lcm(p.sides, 4);
  int m = p.segments;
  if (m == 0) {
    // Chord error of the round hole (and round outer boundary) <= 0.02 mm.
    const double r_max = p.sides == 0 ? p.outer_mm / 2 : p.inner_mm / 2;
    const double s = std::min(0.02, 0.5 * r_max);
    m = static_cast<int>(std::ceil(M_PI / std::acos(1.0 - s / r_max)));
  }
  // Rounded up to a multiple of the step, but not past validate_ring's 4096
  // (--segments 4096 on a hex ring gave 4104 and failed its own check).
  const int up = (m + step - 1) / step * step;
  return std::max(step, up > 4096 ? 4096 / step * step : up);
}

double ring_outer_radius(const RingParams& p, double theta) {
  if (p.sides == 0) return p.outer_mm / 2;
  const double apothem = p.outer_mm / 2;
  const double sector = 2 * M_PI / p.sides;
  double phi = std::fmod(theta, sector);
  if (phi < 0) phi += sector;
  return apothem / std::cos(phi - sector / 2);
}

Mesh make_ring_mesh(const RingParams& p) {
  validate_ring(p);
  const int m = ring_segments(p);
  const double h2 = p.height_mm / 2, r_in = p.inner_mm / 2;
  Mesh mesh;
  // Vertex layout per angle j: outer top, outer bottom, inner top, inner bottom.
  for (int j = 0; j < m; ++j) {
    const double t = 2 * M_PI * j / m;
    const double c = std::cos(t), s = std::sin(t);
    const double r_out = ring_outer_radius(p, t);
    mesh.vertices.emplace_back(r_out * c, r_out * s, h2);
    mesh.vertices.emplace_back(r_out * c, r_out * s, -h2);
    mesh.vertices.emplace_back(r_in * c, r_in * s, h2);
    mesh.vertices.emplace_back(r_in * c, r_in * s, -h2);
  }
  auto id = [m](int j, int k) { return 4 * (j % m) + k; };
  auto quad = [&](int a, int b, int c, int d) {  // a-b-c-d counter-clockwise from outside
    mesh.faces.emplace_back(a, b, c);
    mesh.faces.emplace_back(a, c, d);
  };
  for (int j = 0; j < m; ++j) {
    const int ot0 = id(j, 0), ob0 = id(j, 1), it0 = id(j, 2), ib0 = id(j, 3);
    const int ot1 = id(j + 1, 0), ob1 = id(j + 1, 1), it1 = id(j + 1, 2), ib1 = id(j + 1, 3);
    quad(it0, ot0, ot1, it1);  // top (+z)
    quad(ib0, ib1, ob1, ob0);  // bottom (-z)
    quad(ob0, ob1, ot1, ot0);  // outer wall (radially out)
    quad(ib0, it0, it1, ib1);  // inner wall (towards the axis)
  }
  return mesh;
}

double ring_ideal_volume(const RingParams& p) {
  const double hole = M_PI * p.inner_mm * p.inner_mm / 4;
  double outer;
  if (p.sides == 0) {
    outer = M_PI * p.outer_mm * p.outer_mm / 4;
  } else {
    const double a = p.outer_mm / 2;  // apothem
    outer = p.sides * a * a * std::tan(M_PI / p.sides);
  }
  return (outer - hole) * p.height_mm;
}

double ring_ideal_diameter(const RingParams& p) {
  if (p.sides == 0) return std::hypot(p.outer_mm, p.height_mm);
  // Widest pair of corners of a regular n-gon: 2 R sin(pi floor(n/2) / n).
  const double circumradius = p.outer_mm / 2 / std::cos(M_PI / p.sides);
  const double planar = 2 * circumradius * std::sin(M_PI * (p.sides / 2) / p.sides);
  return std::hypot(planar, p.height_mm);
}

}  // namespace binpick
