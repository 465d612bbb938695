#pragma once
// binpick's addition before section 2 (the paper uses one frame): a static
// bin seen for several frames. A Kinect v2's noise is mostly temporal: the
// depth noise of each pixel, and which surface an edge pixel sees (its
// lateral jitter, ~1.6 px), change from frame to frame. The per-pixel median
// of N frames keeps each pixel on the surface it sees most often (a sharp
// edge where the true edge is) and cuts the depth noise by about sqrt(N);
// a mean would blend the two sides of an edge into flying pixels.
// Systematic errors (multipath, the lens) stay.
#include <vector>

#include "pipeline/types/camera.hpp"

namespace binpick {

// Per pixel: the median of the valid depths (> 0), 0 when fewer than half
// the frames are valid there; IR: the median of the frames. The camera,
// timestamp and source id are the first frame's. One frame is returned as it
// is. Throws binpick::Error for no frames, or frames whose images differ in
// size or type from the first (CV_32F depth and IR, as Frame says).
Frame fuse_frames(const std::vector<Frame>& frames);

}  // namespace binpick
