// Embree appears only in this file.
#include "sim/render/ray_scene.hpp"

#include <embree3/rtcore.h>

#include <cmath>
#include <limits>
#include <map>

#include "pipeline/types/error.hpp"

namespace binpick::render {
namespace {

constexpr unsigned kFirstObjectGeomId = 1000;  // static meshes use ids below

RTCScene build_mesh_scene(RTCDevice device, const Mesh& m) {
  RTCScene scene = rtcNewScene(device);
  RTCGeometry g = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
  auto* v = static_cast<float*>(
      rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), m.vertices.size()));
  for (size_t i = 0; i < m.vertices.size(); ++i)
    for (int k = 0; k < 3; ++k) v[3 * i + k] = static_cast<float>(m.vertices[i][k]);
  auto* f = static_cast<unsigned*>(
      rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), m.faces.size()));
  for (size_t i = 0; i < m.faces.size(); ++i)
    for (int k = 0; k < 3; ++k) f[3 * i + k] = static_cast<unsigned>(m.faces[i][k]);
  rtcCommitGeometry(g);
  rtcAttachGeometry(scene, g);
  rtcReleaseGeometry(g);
  rtcSetSceneBuildQuality(scene, RTC_BUILD_QUALITY_HIGH);
  rtcCommitScene(scene);
  return scene;
}

void init_ray(RTCRayHit& rh, const Eigen::Vector3f& o, const Eigen::Vector3f& d, float t_min) {
  rh.ray.org_x = o.x();
  rh.ray.org_y = o.y();
  rh.ray.org_z = o.z();
  rh.ray.dir_x = d.x();
  rh.ray.dir_y = d.y();
  rh.ray.dir_z = d.z();
  rh.ray.tnear = t_min;
  rh.ray.tfar = std::numeric_limits<float>::infinity();
  rh.ray.mask = 0xFFFFFFFFu;
  rh.ray.time = 0;
  rh.ray.flags = 0;
  rh.ray.id = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
}

}  // namespace

struct RayScene::Impl {
  RTCDevice device = nullptr;
  RTCScene top = nullptr;
  std::vector<RTCScene> model_scenes;
  std::vector<float> model_albedo;
  std::vector<float> static_albedo;
  struct Placed {
    int model_index;
    Isometry3 T_world_obj;
    Eigen::Matrix3f R_world_obj;
  };
  std::map<int, Placed> placed;  // object id -> instance
  std::vector<const Placed*> by_id;  // dense lookup for the hit path (ids are small)
  int commits = 0;

  Hit finish(const RTCRayHit& rh, const Eigen::Vector3f& d) const {
    Hit h;
    if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return h;
    h.t = rh.ray.tfar;
    h.dist_mm = rh.ray.tfar * d.norm();
    Eigen::Vector3f n(rh.hit.Ng_x, rh.hit.Ng_y, rh.hit.Ng_z);
    const unsigned inst = rh.hit.instID[0];
    if (inst != RTC_INVALID_GEOMETRY_ID) {
      const int id = static_cast<int>(inst - kFirstObjectGeomId);
      const Placed& p = *by_id[id];
      n = p.R_world_obj * n;  // Ng is in the instanced mesh's frame
      h.object_id = id;
      h.albedo = model_albedo[p.model_index];
    } else {
      h.object_id = kStaticHit;
      h.albedo = static_albedo.at(rh.hit.geomID);
    }
    n.normalize();
    if (n.dot(d) > 0) n = -n;
    h.normal_world = n;
    return h;
  }
};

RayScene::RayScene(const std::vector<const Mesh*>& models, const std::vector<float>& model_albedo)
    : impl_(std::make_unique<Impl>()) {
  // Default config: "threads=1" would install a TBB global limit that also
  // serialises binpick's own per-row parallel loops. Ray results do not
  // depend on Embree's build threads.
  impl_->device = rtcNewDevice(nullptr);
  if (!impl_->device) throw make_error("render", "cannot create an Embree device", "Check the Embree install");
  impl_->top = rtcNewScene(impl_->device);
  rtcSetSceneBuildQuality(impl_->top, RTC_BUILD_QUALITY_LOW);  // rebuilt between picks
  for (const Mesh* m : models) impl_->model_scenes.push_back(build_mesh_scene(impl_->device, *m));
  impl_->model_albedo = model_albedo;
  rtcCommitScene(impl_->top);
}

RayScene::~RayScene() {
  rtcReleaseScene(impl_->top);
  for (RTCScene s : impl_->model_scenes) rtcReleaseScene(s);
  rtcReleaseDevice(impl_->device);
}

void RayScene::add_static_mesh(const Mesh& mesh_world, float albedo) {
  RTCScene tmp = build_mesh_scene(impl_->device, mesh_world);
  RTCGeometry g = rtcGetGeometry(tmp, 0);
  rtcRetainGeometry(g);
  rtcReleaseScene(tmp);
  const unsigned id = static_cast<unsigned>(impl_->static_albedo.size());
  rtcAttachGeometryByID(impl_->top, g, id);
  rtcReleaseGeometry(g);
  impl_->static_albedo.push_back(albedo);
  rtcCommitScene(impl_->top);
  ++impl_->commits;
}

void RayScene::set_instances(const std::vector<Instance>& instances) {
  Impl& s = *impl_;
  bool changed = false;
  std::map<int, const Instance*> wanted;
  for (const auto& in : instances) wanted[in.id] = &in;
  for (auto it = s.placed.begin(); it != s.placed.end();) {
    if (!wanted.count(it->first)) {
      rtcDetachGeometry(s.top, kFirstObjectGeomId + static_cast<unsigned>(it->first));
      it = s.placed.erase(it);
      changed = true;
    } else {
      ++it;
    }
  }
  for (const auto& [id, in] : wanted) {
    auto it = s.placed.find(id);
    const bool is_new = it == s.placed.end();
    if (!is_new && it->second.T_world_obj.isApprox(in->T_world_obj, 1e-12)) continue;
    RTCGeometry g;
    if (is_new) {
      g = rtcNewGeometry(s.device, RTC_GEOMETRY_TYPE_INSTANCE);
      rtcSetGeometryInstancedScene(g, s.model_scenes.at(in->model_index));
    } else {
      g = rtcGetGeometry(s.top, kFirstObjectGeomId + static_cast<unsigned>(id));
    }
    Eigen::Matrix<float, 3, 4> xfm = in->T_world_obj.matrix().topRows<3>().cast<float>();  // column-major
    rtcSetGeometryTransform(g, 0, RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR, xfm.data());
    rtcCommitGeometry(g);
    if (is_new) {
      rtcAttachGeometryByID(s.top, g, kFirstObjectGeomId + static_cast<unsigned>(id));
      rtcReleaseGeometry(g);
    }
    s.placed[id] = {in->model_index, in->T_world_obj, in->T_world_obj.linear().cast<float>()};
    changed = true;
  }
  if (changed) {
    s.by_id.assign(s.placed.empty() ? 0 : s.placed.rbegin()->first + 1, nullptr);
    for (const auto& [id, p] : s.placed) s.by_id[id] = &p;
    rtcCommitScene(s.top);
    ++s.commits;
  }
}

Hit RayScene::cast(const Eigen::Vector3f& o, const Eigen::Vector3f& d, float t_min) const {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRayHit rh;
  init_ray(rh, o, d, t_min);
  rtcIntersect1(impl_->top, &ctx, &rh);
  return impl_->finish(rh, d);
}

void RayScene::cast_many(const Eigen::Vector3f& o, const std::vector<Eigen::Vector3f>& dirs,
                         std::vector<Hit>& out) const {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;  // camera rays of neighbouring pixels
  std::vector<RTCRayHit> rays(dirs.size());
  for (size_t i = 0; i < dirs.size(); ++i) init_ray(rays[i], o, dirs[i], 0);
  rtcIntersect1M(impl_->top, &ctx, rays.data(), static_cast<unsigned>(rays.size()), sizeof(RTCRayHit));
  out.resize(dirs.size());
  for (size_t i = 0; i < dirs.size(); ++i) out[i] = impl_->finish(rays[i], dirs[i]);
}

Hit RayScene::cast_object(int id, const Eigen::Vector3f& o, const Eigen::Vector3f& d) const {
  auto it = impl_->placed.find(id);
  if (it == impl_->placed.end()) return {};
  // Intersect the model's own mesh in the object frame.
  const Isometry3 T_obj_world = it->second.T_world_obj.inverse();
  const Eigen::Vector3f o_obj = (T_obj_world * o.cast<double>()).cast<float>();
  const Eigen::Vector3f d_obj = (T_obj_world.linear() * d.cast<double>()).cast<float>();
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRayHit rh;
  init_ray(rh, o_obj, d_obj, 0);
  rtcIntersect1(impl_->model_scenes[it->second.model_index], &ctx, &rh);
  Hit h;
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return h;
  h.t = rh.ray.tfar;
  h.dist_mm = rh.ray.tfar * d.norm();
  Eigen::Vector3f n = it->second.R_world_obj * Eigen::Vector3f(rh.hit.Ng_x, rh.hit.Ng_y, rh.hit.Ng_z);
  n.normalize();
  if (n.dot(d) > 0) n = -n;
  h.normal_world = n;
  h.object_id = id;
  h.albedo = impl_->model_albedo[it->second.model_index];
  return h;
}

int RayScene::instance_count() const { return static_cast<int>(impl_->placed.size()); }
int RayScene::commits() const { return impl_->commits; }

Mesh bin_mesh(double X, double Y, double H, double t, double F) {
  Mesh m;
  const double x = X / 2, y = Y / 2;
  append(m, make_box_mesh({-x - t, -y - t, -F}, {x + t, y + t, 0}));    // floor
  append(m, make_box_mesh({-x - t, y, 0}, {x + t, y + t, H}));          // +y wall
  append(m, make_box_mesh({-x - t, -y - t, 0}, {x + t, -y, H}));        // -y wall
  append(m, make_box_mesh({x, -y, 0}, {x + t, y, H}));                  // +x wall
  append(m, make_box_mesh({-x - t, -y, 0}, {-x, y, H}));                // -x wall
  append(m, make_box_mesh({-2000, -2000, -F - 20}, {2000, 2000, -F}));  // table
  return m;
}

}  // namespace binpick::render
