#pragma once
// The point of a triangle closest to a point: the registration's
// point-to-model distance (float) and the symmetry check of object models
// (double) share it.
#include <Eigen/Core>

namespace binpick {

// The point of triangle (a, b, c) closest to p (Ericson, Real-Time Collision
// Detection, 5.1.5: by the Voronoi region of p).
template <typename Scalar>
Eigen::Matrix<Scalar, 3, 1> closest_on_triangle(const Eigen::Matrix<Scalar, 3, 1>& p, const Eigen::Matrix<Scalar, 3, 1>& a,
                                                const Eigen::Matrix<Scalar, 3, 1>& b,
                                                const Eigen::Matrix<Scalar, 3, 1>& c) {
  const Eigen::Matrix<Scalar, 3, 1> ab = b - a, ac = c - a, ap = p - a;
  const Scalar d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Eigen::Matrix<Scalar, 3, 1> bp = p - b;
  const Scalar d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const Scalar vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + d1 / (d1 - d3) * ab;
  const Eigen::Matrix<Scalar, 3, 1> cp = p - c;
  const Scalar d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const Scalar vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + d2 / (d2 - d6) * ac;
  const Scalar va = d3 * d6 - d5 * d4;
  if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0) return b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b);
  const Scalar den = 1 / (va + vb + vc);
  return a + ab * (vb * den) + ac * (vc * den);
}

}  // namespace binpick
