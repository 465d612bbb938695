#include "pipeline/sources/freenect2_source.hpp"

#include <algorithm>
#include <cmath>

#include "pipeline/types/error.hpp"

#ifdef BINPICK_HAVE_FREENECT2
#include <libfreenect2/frame_listener_impl.h>
#include <libfreenect2/libfreenect2.hpp>
#include <libfreenect2/logger.h>
#include <libfreenect2/packet_pipeline.h>
#endif

namespace binpick {

CameraModel camera_from_freenect2(const Freenect2IrParams& p, int width, int height, bool unmirror) {
  if (!(p.fx > 0) || !(p.fy > 0) || width <= 0 || height <= 0)
    throw make_error("libfreenect2 IR camera parameters",
                     "focal lengths and image size must be positive (fx " + std::to_string(p.fx) + ", fy " +
                         std::to_string(p.fy) + ", " + std::to_string(width) + " x " + std::to_string(height) + ")",
                     "The device gave no calibration: replug the Kinect v2 and retry");
  CameraModel c;
  c.width = width;
  c.height = height;
  c.fx = p.fx;
  c.fy = p.fy;
  c.cx = unmirror ? (width - 1) - p.cx : p.cx;
  c.cy = p.cy;
  c.k1 = p.k1;
  c.k2 = p.k2;
  c.k3 = p.k3;
  c.p1 = p.p1;
  c.p2 = unmirror ? -p.p2 : p.p2;
  return c;
}

Frame frame_from_freenect2(const float* depth, const float* ir, int width, int height, const CameraModel& camera,
                           bool unmirror) {
  if (!depth || !ir) throw make_error("libfreenect2 frame", "missing depth or IR buffer", "Stream both Depth and Ir");
  if (width != camera.width || height != camera.height)
    throw make_error("libfreenect2 frame",
                     std::to_string(width) + " x " + std::to_string(height) + " differs from the camera's " +
                         std::to_string(camera.width) + " x " + std::to_string(camera.height),
                     "Use the camera of the same device (camera_from_freenect2)");
  Frame f;
  f.camera = camera;
  f.depth_mm.create(height, width, CV_32F);
  f.ir.create(height, width, CV_32F);
  for (int v = 0; v < height; ++v)
    for (int u = 0; u < width; ++u) {
      const int src = v * width + (unmirror ? width - 1 - u : u);
      const float z = depth[src], a = ir[src];
      f.depth_mm.at<float>(v, u) = std::isfinite(z) && z > 0 ? z : 0.0f;
      f.ir.at<float>(v, u) = std::isfinite(a) ? std::min(std::max(a, 0.0f), 65535.0f) : 0.0f;
    }
  return f;
}

#ifdef BINPICK_HAVE_FREENECT2

bool freenect2_available() { return true; }

struct Freenect2Source::Impl {
  libfreenect2::Freenect2 context;
  libfreenect2::SyncMultiFrameListener listener{libfreenect2::Frame::Ir | libfreenect2::Frame::Depth};
  libfreenect2::Freenect2Device* device = nullptr;  // owns its packet pipeline
  bool started = false;
  Freenect2Params params;
  CameraModel camera;
  std::string serial;

  ~Impl() {
    if (!device) return;
    if (started) device->stop();
    device->close();
    delete device;
  }
};

namespace {
libfreenect2::PacketPipeline* make_packet_pipeline(const std::string& name) {
  if (name == "cpu") return new libfreenect2::CpuPacketPipeline();
#ifdef LIBFREENECT2_WITH_OPENGL_SUPPORT
  if (name == "opengl") return new libfreenect2::OpenGLPacketPipeline();
#endif
#ifdef LIBFREENECT2_WITH_OPENCL_SUPPORT
  if (name == "opencl") return new libfreenect2::OpenCLPacketPipeline();
#endif
#ifdef LIBFREENECT2_WITH_CUDA_SUPPORT
  if (name == "cuda") return new libfreenect2::CudaPacketPipeline();
#endif
  throw make_error("Kinect v2 pipeline " + name, "unknown, or not in this libfreenect2 build",
                   "Use cpu, or rebuild libfreenect2 with OpenGL / OpenCL / CUDA");
}
}  // namespace

Freenect2Source::Freenect2Source(const Freenect2Params& params) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.params = params;
  libfreenect2::setGlobalLogger(libfreenect2::createConsoleLogger(libfreenect2::Logger::Warning));
  std::unique_ptr<libfreenect2::PacketPipeline> decoding(make_packet_pipeline(params.pipeline));  // a bad name first
  if (m.context.enumerateDevices() == 0)
    throw make_error("Kinect v2", "no device found", "Connect a Kinect v2 to a USB 3 port (and check its udev rules)");
  m.serial = params.serial.empty() ? m.context.getDefaultDeviceSerialNumber() : params.serial;
  m.device = m.context.openDevice(m.serial, decoding.release());  // the device owns it, and deletes it on failure
  if (!m.device)
    throw make_error("Kinect v2 " + m.serial, "cannot be opened",
                     params.serial.empty() ? "Check that no other program uses it"
                                           : "Check the serial number (libfreenect2's Protonect lists it)");
  m.device->setIrAndDepthFrameListener(&m.listener);
  if (!m.device->startStreams(false, true))
    throw make_error("Kinect v2 " + m.serial, "depth and IR streams do not start", "Replug the device and retry");
  m.started = true;
  const auto ir = m.device->getIrCameraParams();
  m.camera = camera_from_freenect2({ir.fx, ir.fy, ir.cx, ir.cy, ir.k1, ir.k2, ir.k3, ir.p1, ir.p2}, 512, 424,
                                   params.unmirror);
}

Freenect2Source::~Freenect2Source() = default;

Frame Freenect2Source::next() {
  Impl& m = *impl_;
  libfreenect2::FrameMap frames;
  if (!m.listener.waitForNewFrame(frames, m.params.timeout_ms))
    throw make_error("Kinect v2 " + m.serial, "no frame within " + std::to_string(m.params.timeout_ms) + " ms",
                     "Check the USB 3 connection and the power supply");
  const libfreenect2::Frame* d = frames[libfreenect2::Frame::Depth];
  const libfreenect2::Frame* a = frames[libfreenect2::Frame::Ir];
  Frame f;
  try {
    if (!d || !a || d->bytes_per_pixel != 4 || a->bytes_per_pixel != 4 || d->width != a->width ||
        d->height != a->height)
      throw make_error("Kinect v2 " + m.serial, "frame without float depth and IR", "Replug the device and retry");
    f = frame_from_freenect2(reinterpret_cast<const float*>(d->data), reinterpret_cast<const float*>(a->data),
                             static_cast<int>(d->width), static_cast<int>(d->height), m.camera, m.params.unmirror);
    f.timestamp_s = d->timestamp * 0.125e-3;  // libfreenect2: units of 0.125 ms
    f.source_id = "kinect:" + m.serial + "#" + std::to_string(d->sequence);
  } catch (...) {
    m.listener.release(frames);
    throw;
  }
  m.listener.release(frames);
  return f;
}

const CameraModel& Freenect2Source::camera() const { return impl_->camera; }
const std::string& Freenect2Source::serial() const { return impl_->serial; }

#else  // built without libfreenect2

bool freenect2_available() { return false; }

struct Freenect2Source::Impl {
  CameraModel camera;
  std::string serial;
};

Freenect2Source::Freenect2Source(const Freenect2Params&) {
  throw make_error("Kinect v2", "this binpick was built without libfreenect2 (it is not a Debian package)",
                   "Build and install libfreenect2, then rebuild binpick with "
                   "-Dfreenect2_DIR=PREFIX/lib/cmake/freenect2; or record frames elsewhere and replay them with "
                   "--source file:DIR");
}

Freenect2Source::~Freenect2Source() = default;
Frame Freenect2Source::next() { return {}; }
const CameraModel& Freenect2Source::camera() const { return impl_->camera; }
const std::string& Freenect2Source::serial() const { return impl_->serial; }

#endif

}  // namespace binpick
