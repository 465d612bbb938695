#pragma once
// binpick's addition before section 2 (the paper uses one frame): a static
// bin seen for several frames. A Kinect v2's noise is mostly temporal: the
// depth noise of each pixel, and which surface an edge pixel sees (its
// lateral jitter, ~1.6 px), change from frame to frame. Fusing N frames per
// pixel keeps each pixel on the surface it sees most often (a sharp edge
// where the true edge is) and cuts the depth noise by about sqrt(N); a mean
// would blend the two sides of an edge into flying pixels.
// Systematic errors (multipath, the lens) stay.
//
// Why not the plain per-pixel median (binpick's fusion until 2026-12-25):
// at an edge pixel that sees a ring's face in 3 frames of 5 and the floor
// 5 mm below in 2, the median is the deepest of the 3 face samples, about
// 0.85 sigma too far; and a one-frame multipath spike pulls it the same
// way. On a ring whose face is 2 px wide nearly every pixel is such a
// pixel: a 25 mm round ring's fused poses lay 2.2 mm deep, and
// `bench --capture-frames 5` took it from 69 % to 31 % precision
// (bench/experiments/NOTES.md, "The fused surface").
#include <vector>

#include "pipeline/types/camera.hpp"

namespace binpick {

// Per pixel, depth: of the valid samples (> 0), the median of those within
// surface_tol_mm of the surface that a majority of them see (located by the
// median of the floor(n/2) + 1 consecutive sorted samples of least range,
// Rousseeuw's shortest half). Where that surface holds no majority (the
// samples scattered), the median of all. 0 when fewer than half the frames
// are valid there. Samples of one surface under the Kinect v2's axial noise
// (about 1.2 mm at 700 mm) lie within 3.5 mm (3 sigma) of it, and a ring's
// face lies 5 mm or more above the floor, so the default keeps the face's
// samples and drops most of the floor's.
// IR: the median of the frames. The camera, timestamp and source id are the
// first frame's. One frame is returned as it is. Throws binpick::Error for
// no frames, frames whose images differ in size or type from the first
// (CV_32F depth and IR, as Frame says), or a negative tolerance.
Frame fuse_frames(const std::vector<Frame>& frames, float surface_tol_mm = 3.5f);

}  // namespace binpick
