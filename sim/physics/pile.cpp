// Bullet appears only in sim/physics. Internally the world is in centimetres
// (1 unit = 10 mm, gravity 981 units/s^2) so that rings of 5-70 mm sit in
// Bullet's tuned range of 0.05-10 units; every interface stays in mm.
#include "sim/physics/pile.hpp"

#include <btBulletDynamicsCommon.h>
#include <LinearMath/btConvexHullComputer.h>
#include <LinearMath/btGeometryUtil.h>

#include <algorithm>
#include <cmath>
#include <Eigen/Eigenvalues>

#include "pipeline/types/error.hpp"
#include "pipeline/types/rng.hpp"

extern btScalar gDeactivationTime;

namespace binpick::physics {
namespace {

constexpr double kUnitsPerMm = 0.1;
constexpr double kGravityMmS2 = 9810.0;

btVector3 to_bt(const Eigen::Vector3d& p_mm) {
  return btVector3(btScalar(p_mm.x() * kUnitsPerMm), btScalar(p_mm.y() * kUnitsPerMm),
                   btScalar(p_mm.z() * kUnitsPerMm));
}

Isometry3 from_bt(const btTransform& T) {
  Isometry3 out = Isometry3::Identity();
  const btMatrix3x3& R = T.getBasis();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out.linear()(r, c) = R[r][c];
  const btVector3& t = T.getOrigin();
  out.translation() = Eigen::Vector3d(t.x(), t.y(), t.z()) / kUnitsPerMm;
  return out;
}

btTransform to_bt(const Isometry3& T) {
  const Eigen::Matrix3d& R = T.linear();
  btMatrix3x3 B(btScalar(R(0, 0)), btScalar(R(0, 1)), btScalar(R(0, 2)), btScalar(R(1, 0)), btScalar(R(1, 1)),
                btScalar(R(1, 2)), btScalar(R(2, 0)), btScalar(R(2, 1)), btScalar(R(2, 2)));
  return btTransform(B, to_bt(Eigen::Vector3d(T.translation())));
}

// Volume of the convex hull of a point set (mm^3).
double hull_volume(const std::vector<Eigen::Vector3d>& pts) {
  std::vector<double> flat;
  for (const auto& p : pts) flat.insert(flat.end(), {p.x(), p.y(), p.z()});
  btConvexHullComputer hull;
  hull.compute(flat.data(), 3 * sizeof(double), static_cast<int>(pts.size()), 0, 0);
  double v = 0;
  for (int f = 0; f < hull.faces.size(); ++f) {
    const btConvexHullComputer::Edge* e0 = &hull.edges[hull.faces[f]];
    const btVector3 a = hull.vertices[e0->getSourceVertex()];
    for (const btConvexHullComputer::Edge* e = e0->getNextEdgeOfFace();
         e->getNextEdgeOfFace() != e0; e = e->getNextEdgeOfFace()) {
      const btVector3 b = hull.vertices[e->getSourceVertex()];
      const btVector3 c = hull.vertices[e->getNextEdgeOfFace()->getSourceVertex()];
      v += a.dot(b.cross(c)) / 6.0;
    }
  }
  return std::abs(v);
}

// One model's rigid-body template: the compound shape in the body frame (the
// principal frame at the centre of mass) and T_obj_body to report object poses.
struct BodyTemplate {
  std::unique_ptr<btCompoundShape> compound;
  std::vector<std::unique_ptr<btConvexHullShape>> pieces;
  Isometry3 T_obj_body = Isometry3::Identity();
  btScalar mass = 1;
  btVector3 inertia;
  double bound_radius_mm = 0;  // about the centre of mass
  double min_extent_mm = 0;
};

BodyTemplate make_template(const ObjectModel& m, double margin_mm) {
  BodyTemplate bt;
  const MassProperties mp = mass_properties(m.mesh);
  const double density_g_mm3 = m.mass_g / mp.volume_mm3;
  const Eigen::Matrix3d I = density_g_mm3 * mp.inertia_unit_density;  // g mm^2
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(I);
  Eigen::Matrix3d R = eig.eigenvectors();
  if (R.determinant() < 0) R.col(2) = -R.col(2);
  bt.T_obj_body.linear() = R;
  bt.T_obj_body.translation() = mp.centroid_mm;
  const Isometry3 T_body_obj = bt.T_obj_body.inverse();
  bt.mass = btScalar(m.mass_g);
  const Eigen::Vector3d principal = eig.eigenvalues() * kUnitsPerMm * kUnitsPerMm;
  bt.inertia = btVector3(btScalar(principal.x()), btScalar(principal.y()), btScalar(principal.z()));
  for (const auto& v : m.mesh.vertices)
    bt.bound_radius_mm = std::max(bt.bound_radius_mm, (v - mp.centroid_mm).norm());
  bt.min_extent_mm = mesh_bbox(m.mesh).sizes().minCoeff();

  if (m.collision == CollisionMethod::ConvexHull) {
    const double hv = hull_volume(m.mesh.vertices);
    if (mp.volume_mm3 < 0.98 * hv)
      throw make_error(m.yaml_path.string() + ": physics.collision",
                       "convex_hull on a non-convex part (mesh fills only " +
                           std::to_string(int(100 * mp.volume_mm3 / hv)) + " % of its hull): the hull would fill "
                           "its holes and piles would be wrong",
                       "Use collision: hacd");
  }

  const btScalar margin = btScalar(margin_mm * kUnitsPerMm);
  bt.compound = std::make_unique<btCompoundShape>(true, 64);
  for (const auto& piece_mm : convex_pieces(m)) {
    // Shrink each piece by the margin (Bullet adds the margin back around
    // the hull), so contacts happen at the true surface.
    btAlignedObjectArray<btVector3> verts, planes, shrunk;
    for (const auto& p : piece_mm) verts.push_back(to_bt(Eigen::Vector3d(T_body_obj * p)));
    btGeometryUtil::getPlaneEquationsFromVertices(verts, planes);
    for (int i = 0; i < planes.size(); ++i) planes[i][3] += margin;
    btGeometryUtil::getVerticesFromPlaneEquations(planes, shrunk);
    if (shrunk.size() < 4) continue;  // a sliver thinner than 2 margins
    auto hull = std::make_unique<btConvexHullShape>(&shrunk[0].getX(), shrunk.size(), sizeof(btVector3));
    hull->setMargin(margin);
    hull->optimizeConvexHull();
    bt.compound->addChildShape(btTransform::getIdentity(), hull.get());
    bt.pieces.push_back(std::move(hull));
  }
  if (bt.pieces.empty())
    throw make_error(m.mesh_path.string(), "collision shape has no convex pieces",
                     "The part may be thinner than twice the collision margin");
  return bt;
}

}  // namespace

struct Pile::Impl {
  BinSpec bin;
  PhysicsParams params;
  std::vector<ObjectModel> models;
  std::vector<BodyTemplate> templates;

  btDefaultCollisionConfiguration config;
  btCollisionDispatcher dispatcher{&config};
  btDbvtBroadphase broadphase;
  btSequentialImpulseConstraintSolver solver;
  btDiscreteDynamicsWorld world{&dispatcher, &broadphase, &solver, &config};

  std::vector<std::unique_ptr<btCollisionShape>> static_shapes;
  std::vector<std::unique_ptr<btRigidBody>> static_bodies;
  std::vector<std::unique_ptr<btDefaultMotionState>> static_motion;

  struct Body {
    int id;
    int model_index;
    std::unique_ptr<btDefaultMotionState> motion;
    std::unique_ptr<btRigidBody> body;
    double rest_time_s = 0;
  };
  std::vector<Body> bodies;  // insertion order = Bullet's order (determinism)
  int next_id = 0;

  double dt() const { return 1.0 / params.substep_hz; }

  void add_static_box(const Eigen::Vector3d& half_mm, const Eigen::Vector3d& center_mm) {
    auto shape = std::make_unique<btBoxShape>(to_bt(half_mm));
    shape->setMargin(btScalar(params.collision_margin_mm * kUnitsPerMm));
    add_static(std::move(shape), center_mm);
  }

  void add_static(std::unique_ptr<btCollisionShape> shape, const Eigen::Vector3d& center_mm) {
    auto motion = std::make_unique<btDefaultMotionState>(btTransform(btQuaternion::getIdentity(), to_bt(center_mm)));
    btRigidBody::btRigidBodyConstructionInfo info(0, motion.get(), shape.get());
    info.m_friction = btScalar(std::sqrt(bin.friction));  // geometric mean with the object's, see add_body
    info.m_restitution = btScalar(bin.restitution);
    auto body = std::make_unique<btRigidBody>(info);
    world.addRigidBody(body.get());
    static_shapes.push_back(std::move(shape));
    static_motion.push_back(std::move(motion));
    static_bodies.push_back(std::move(body));
  }

  void build_bin() {
    const double X = bin.inner_x_mm / 2, Y = bin.inner_y_mm / 2, t = bin.wall_thickness_mm,
                 H = bin.wall_height_mm, F = bin.floor_thickness_mm;
    add_static_box({X + t, Y + t, F / 2}, {0, 0, -F / 2});               // floor
    add_static_box({X + t, t / 2, H / 2}, {0, Y + t / 2, H / 2});        // +y wall
    add_static_box({X + t, t / 2, H / 2}, {0, -Y - t / 2, H / 2});       // -y wall
    add_static_box({t / 2, Y, H / 2}, {X + t / 2, 0, H / 2});            // +x wall
    add_static_box({t / 2, Y, H / 2}, {-X - t / 2, 0, H / 2});           // -x wall
    // The table the bin stands on, so that escaped parts stop and are reported.
    auto table = std::make_unique<btStaticPlaneShape>(btVector3(0, 0, 1), btScalar(0));
    add_static(std::move(table), {0, 0, -F});
  }

  int add_body(int model_index, const Isometry3& T_world_obj) {
    if (model_index < 0 || model_index >= static_cast<int>(models.size()))
      throw make_error("physics", "model index " + std::to_string(model_index) + " out of range", "");
    const BodyTemplate& tpl = templates[model_index];
    const ObjectModel& m = models[model_index];
    Body b;
    b.id = next_id++;
    b.model_index = model_index;
    b.motion = std::make_unique<btDefaultMotionState>(to_bt(T_world_obj * tpl.T_obj_body));
    btRigidBody::btRigidBodyConstructionInfo info(tpl.mass, b.motion.get(), tpl.compound.get(), tpl.inertia);
    // Bullet multiplies the two bodies' coefficients; the square root makes a
    // pair's friction the geometric mean, so object.yaml's value is the
    // coefficient against a like surface.
    info.m_friction = btScalar(std::sqrt(m.friction));
    info.m_restitution = btScalar(m.restitution);
    info.m_linearDamping = btScalar(params.linear_damping);
    info.m_angularDamping = btScalar(params.angular_damping);
    info.m_linearSleepingThreshold = btScalar(params.rest_linear_mm_s * kUnitsPerMm);
    info.m_angularSleepingThreshold = btScalar(params.rest_angular_deg_s * M_PI / 180.0);
    b.body = std::make_unique<btRigidBody>(info);
    b.body->setUserIndex(b.id);
    if (params.ccd) {
      b.body->setCcdMotionThreshold(btScalar(0.5 * tpl.min_extent_mm * kUnitsPerMm));
      b.body->setCcdSweptSphereRadius(btScalar(0.4 * tpl.min_extent_mm * kUnitsPerMm));
    }
    world.addRigidBody(b.body.get());
    bodies.push_back(std::move(b));
    return bodies.back().id;
  }

  Isometry3 T_world_obj(const Body& b) const {
    return from_bt(b.body->getWorldTransform()) * templates[b.model_index].T_obj_body.inverse();
  }

  bool in_bin(const Body& b) const {
    const btVector3& c = b.body->getWorldTransform().getOrigin();
    const double x = c.x() / kUnitsPerMm, y = c.y() / kUnitsPerMm, z = c.z() / kUnitsPerMm;
    return std::abs(x) <= bin.inner_x_mm / 2 && std::abs(y) <= bin.inner_y_mm / 2 && z >= -1.0;
  }

  bool slow(const Body& b) const {
    if (b.body->getActivationState() == ISLAND_SLEEPING) return true;
    const double v = b.body->getLinearVelocity().length() / kUnitsPerMm;
    const double w = b.body->getAngularVelocity().length() * 180.0 / M_PI;
    return v < params.rest_linear_mm_s && w < params.rest_angular_deg_s;
  }

  void step() {
    world.stepSimulation(btScalar(dt()), 0);  // maxSubSteps 0: exactly one step of dt
    for (auto& b : bodies) b.rest_time_s = slow(b) ? b.rest_time_s + dt() : 0.0;
  }

  // `on_second`, if given, hears each simulated second (drop's progress).
  SettleReport settle(const std::function<void(double sim_time_s)>& on_second = {}) {
    SettleReport r;
    const int64_t second = static_cast<int64_t>(std::ceil(params.substep_hz));
    const int64_t max_steps = static_cast<int64_t>(std::ceil(params.max_settle_s * params.substep_hz));
    auto all_rest = [&] {
      for (const auto& b : bodies)
        if (b.rest_time_s < params.rest_hold_s) return false;
      return true;
    };
    while (!all_rest() && r.steps < max_steps) {
      step();
      ++r.steps;
      if (on_second && r.steps % second == 0) on_second(r.steps * dt());
    }
    r.sim_time_s = r.steps * dt();
    r.settled = all_rest();
    for (const auto& b : bodies) {
      if (!in_bin(b)) r.left_bin.push_back(b.id);
      if (b.rest_time_s < params.rest_hold_s) r.not_at_rest.push_back(b.id);
    }
    return r;
  }

  // Highest point of any object's bounding sphere, or the floor. Waves spawn
  // just above it (inside the walls while the pile is low): parts are poured
  // in from a low height, not thrown from above the walls.
  double top_mm() const {
    double top = 0;
    for (const auto& b : bodies)
      top = std::max(top, b.body->getWorldTransform().getOrigin().z() / kUnitsPerMm +
                              templates[b.model_index].bound_radius_mm);
    return top;
  }
};

Pile::Pile(const BinSpec& bin, const PhysicsParams& params, std::vector<ObjectModel> models)
    : impl_(std::make_unique<Impl>()) {
  auto check = [](bool ok, const std::string& what) {
    if (!ok) throw make_error("physics", what, "Fix the experiment config");
  };
  check(bin.inner_x_mm > 0 && bin.inner_y_mm > 0, "bin inner size must be > 0");
  check(bin.wall_height_mm > 0 && bin.wall_thickness_mm > 0 && bin.floor_thickness_mm > 0,
        "bin wall height, wall thickness and floor thickness must be > 0");
  check(params.substep_hz >= 60, "substep_hz must be >= 60");
  check(params.wave_size >= 1, "wave_size must be >= 1");
  impl_->bin = bin;
  impl_->params = params;
  impl_->models = std::move(models);
  // One solver thread, fixed order: the same seed gives the same pile.
  impl_->world.setGravity(btVector3(0, 0, btScalar(-kGravityMmS2 * kUnitsPerMm)));
  impl_->world.getSolverInfo().m_numIterations = params.solver_iterations;
  impl_->world.getSolverInfo().m_solverMode &= ~SOLVER_RANDMIZE_ORDER;
  gDeactivationTime = btScalar(params.rest_hold_s);
  for (const auto& m : impl_->models) impl_->templates.push_back(make_template(m, params.collision_margin_mm));
  impl_->build_bin();
}

Pile::~Pile() {
  for (auto& b : impl_->bodies) impl_->world.removeRigidBody(b.body.get());
  for (auto& b : impl_->static_bodies) impl_->world.removeRigidBody(b.get());
}

SettleReport Pile::drop(const std::vector<int>& model_indices, uint64_t seed,
                        const std::function<void(const DropProgress&)>& on_progress) {
  Impl& s = *impl_;
  DropProgress progress;
  progress.total = static_cast<int>(model_indices.size());
  Rng rng(seed);
  size_t next = 0;
  int64_t falling_steps = 0;
  while (next < model_indices.size()) {
    // One wave: a layer of non-overlapping bounding spheres above everything.
    const double gap = s.params.spawn_gap_mm;
    double max_r = 0;
    for (size_t i = next; i < model_indices.size() && i < next + s.params.wave_size; ++i)
      max_r = std::max(max_r, s.templates.at(model_indices[i]).bound_radius_mm);
    const double z_layer = s.top_mm() + max_r + gap;
    std::vector<std::pair<Eigen::Vector3d, double>> placed;  // centre, radius
    int misses = 0;
    while (next < model_indices.size() && static_cast<int>(placed.size()) < s.params.wave_size && misses < 200) {
      const int mi = model_indices[next];
      const double r = s.templates.at(mi).bound_radius_mm;
      const double hx = std::max(0.0, s.bin.inner_x_mm / 2 - r), hy = std::max(0.0, s.bin.inner_y_mm / 2 - r);
      const Eigen::Vector3d c(rng.uniform(-hx, hx), rng.uniform(-hy, hy), z_layer);
      // Uniform random rotation (Shoemake 1992).
      const double u1 = rng.uniform(), u2 = rng.uniform(), u3 = rng.uniform();
      const Eigen::Quaterniond q(std::sqrt(u1) * std::cos(2 * M_PI * u3), std::sqrt(1 - u1) * std::sin(2 * M_PI * u2),
                                 std::sqrt(1 - u1) * std::cos(2 * M_PI * u2), std::sqrt(u1) * std::sin(2 * M_PI * u3));
      bool free = true;
      for (const auto& [pc, pr] : placed)
        if ((pc - c).norm() < pr + r + gap) free = false;
      if (!free && !placed.empty()) {
        ++misses;
        continue;
      }
      misses = 0;
      // Spawn so that the centre of mass is at c.
      Isometry3 T_world_body = Isometry3::Identity();
      T_world_body.linear() = q.normalized().toRotationMatrix();
      T_world_body.translation() = c;
      s.add_body(mi, T_world_body * s.templates[mi].T_obj_body.inverse());
      placed.emplace_back(c, r);
      ++next;
    }
    // Let the wave fall for a moment; the next one spawns above whatever is
    // highest then, so spawned bounding spheres never overlap.
    if (next < model_indices.size()) {
      const int64_t n = static_cast<int64_t>(std::ceil(s.params.wave_interval_s * s.params.substep_hz));
      for (int64_t k = 0; k < n; ++k) s.step();
      falling_steps += n;
    }
    progress.spawned = static_cast<int>(next);
    progress.sim_time_s = falling_steps * s.dt();
    if (on_progress) on_progress(progress);
  }
  progress.settling = true;
  const double fell_s = falling_steps * s.dt();
  SettleReport r = s.settle([&](double settle_s) {
    progress.sim_time_s = fell_s + settle_s;
    if (on_progress) on_progress(progress);
  });
  r.steps += falling_steps;
  r.sim_time_s = r.steps * s.dt();
  return r;
}

int Pile::place(int model_index, const Isometry3& T_world_obj) { return impl_->add_body(model_index, T_world_obj); }

void Pile::add_peg(const Eigen::Vector2d& center_mm, double radius_mm, double height_mm) {
  auto shape = std::make_unique<btCylinderShapeZ>(to_bt(Eigen::Vector3d(radius_mm, radius_mm, height_mm / 2)));
  shape->setMargin(btScalar(impl_->params.collision_margin_mm * kUnitsPerMm));
  impl_->add_static(std::move(shape), {center_mm.x(), center_mm.y(), height_mm / 2});
}

SettleReport Pile::settle() { return impl_->settle(); }

void Pile::simulate(double seconds) {
  const int64_t n = static_cast<int64_t>(std::ceil(seconds * impl_->params.substep_hz));
  for (int64_t k = 0; k < n; ++k) impl_->step();
}

SettleReport Pile::remove(int id) {
  Impl& s = *impl_;
  auto it = std::find_if(s.bodies.begin(), s.bodies.end(), [id](const Impl::Body& b) { return b.id == id; });
  if (it == s.bodies.end())
    throw make_error("physics", "no object with id " + std::to_string(id) + " in the pile", "");
  // Wake everything that touches the removed object (Bullet does not): its
  // neighbours wake their own contact islands in turn.
  btVector3 lo, hi;
  it->body->getAabb(lo, hi);
  const btVector3 pad(btScalar(0.5), btScalar(0.5), btScalar(0.5));  // 5 mm
  lo -= pad;
  hi += pad;
  s.world.removeRigidBody(it->body.get());
  s.bodies.erase(it);
  for (auto& b : s.bodies) {
    btVector3 blo, bhi;
    b.body->getAabb(blo, bhi);
    if (TestAabbAgainstAabb2(lo, hi, blo, bhi)) {
      b.body->activate(true);
      b.rest_time_s = 0;
    }
  }
  return s.settle();
}

std::vector<ObjectState> Pile::objects() const {
  std::vector<ObjectState> out;
  for (const auto& b : impl_->bodies) {
    ObjectState o;
    o.id = b.id;
    o.model_index = b.model_index;
    o.class_name = impl_->models[b.model_index].class_name;
    o.T_world_obj = impl_->T_world_obj(b);
    o.at_rest = b.rest_time_s >= impl_->params.rest_hold_s;
    o.in_bin = impl_->in_bin(b);
    out.push_back(o);
  }
  return out;
}

const BinSpec& Pile::bin() const { return impl_->bin; }
const PhysicsParams& Pile::params() const { return impl_->params; }
const std::vector<ObjectModel>& Pile::models() const { return impl_->models; }
int Pile::collision_pieces(int model_index) const {
  return static_cast<int>(impl_->templates.at(model_index).pieces.size());
}

double Pile::max_penetration_mm() {
  impl_->world.performDiscreteCollisionDetection();
  double deepest = 0;
  btDispatcher* d = impl_->world.getDispatcher();
  for (int i = 0; i < d->getNumManifolds(); ++i) {
    const btPersistentManifold* m = d->getManifoldByIndexInternal(i);
    for (int c = 0; c < m->getNumContacts(); ++c)
      deepest = std::max(deepest, -m->getContactPoint(c).getDistance() / kUnitsPerMm);
  }
  return deepest;
}

}  // namespace binpick::physics
