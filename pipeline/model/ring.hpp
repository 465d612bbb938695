#pragma once
// The paper's parts: flat rings with an n-gon or round outer boundary and a
// round hole. Origin at the centre, z along the ring axis, faces at z = ±h/2.
#include <vector>

#include "pipeline/model/mesh.hpp"

namespace binpick {

struct RingParams {
  // Across flats for an n-gon (a hex nut's wrench size); the diameter when round.
  double outer_mm = 45;
  double inner_mm = 30;  // hole diameter
  double height_mm = 5;
  int sides = 6;         // 0 = round outer boundary, else >= 3
  int segments = 0;      // angular samples; 0 = auto (chord error <= 0.02 mm)
};

// Throws binpick::Error for negative sizes, inner >= outer, sides 1..2, ...
void validate_ring(const RingParams& p);

// The segment count actually used (auto resolved; a multiple of sides and 4).
int ring_segments(const RingParams& p);

// Distance from the axis to the outer boundary at polar angle theta (rad).
// n-gon corners lie at theta = k * 2 pi / sides.
double ring_outer_radius(const RingParams& p, double theta);

// Watertight, outward-oriented mesh.
Mesh make_ring_mesh(const RingParams& p);

// Closed forms for the ideal shape (tests compare the mesh against these).
double ring_ideal_volume(const RingParams& p);
double ring_ideal_diameter(const RingParams& p);

}  // namespace binpick
