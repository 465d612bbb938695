#include "pipeline/model/object_model.hpp"

#include <cctype>
#include <cmath>
#include <cstdio>
#include <map>
#include <sstream>

#include "pipeline/config/yaml_reader.hpp"
#include "pipeline/types/error.hpp"

namespace binpick {
namespace fs = std::filesystem;

Symmetries ring_symmetries(const RingParams& p) {
  Symmetries s;
  const Eigen::Matrix3d flip = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  auto add = [&](const Eigen::Matrix3d& R) {
    Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
    // Round to exact 0/±1 where the trig is exact, for clean files.
    T.topLeftCorner<3, 3>() = R.unaryExpr([](double v) { return std::abs(v) < 1e-15 ? 0.0 : v; });
    s.discrete.push_back(T);
  };
  if (p.sides == 0) {
    s.continuous.push_back(ContinuousSymmetry{});
    add(flip);
    return s;
  }
  for (int k = 1; k < p.sides; ++k)
    add(Eigen::AngleAxisd(2 * M_PI * k / p.sides, Eigen::Vector3d::UnitZ()).toRotationMatrix());
  for (int k = 0; k < p.sides; ++k)
    add(Eigen::AngleAxisd(2 * M_PI * k / p.sides, Eigen::Vector3d::UnitZ()).toRotationMatrix() * flip);
  return s;
}

int ring_collision_pieces(const RingParams& p) {
  // Each sector's hole side is a chord whose ends sit slightly outside the
  // hole, so the hole is wrong by at most r (1 - cos(pi/n)) / (1 + cos(pi/n))
  // either way (physics/collision_shapes.cpp). Keep that <= 0.3 mm.
  const double r = p.inner_mm / 2;
  const double e = std::min(0.3, 0.25 * r);
  int n = static_cast<int>(std::ceil(M_PI / std::acos((r - e) / (r + e))));
  const int step = p.sides == 0 ? 1 : p.sides;
  n = std::max(n, 8);
  return (n + step - 1) / step * step;
}

namespace {

// The ranges the loader accepts. `binpick model` checks its material against
// the same ones before it writes, so that every object.yaml it writes loads.
const NumberRange kAlbedoRange = NumberRange::closed(0, 1);
const NumberRange kDensityRange = {0, 30, true};
const NumberRange kFrictionRange = NumberRange::closed(0, 10);
const NumberRange kRestitutionRange = NumberRange::closed(0, 1);

void check_material(const RingMaterial& m) {
  auto check = [](double v, const NumberRange& r, const char* flag) {
    if (r.contains(v)) return;
    std::ostringstream got;
    got << v;
    throw make_error("ring", std::string(flag) + " must be " + r.text() + ", got " + got.str(), "Fix the value");
  };
  check(m.ir_albedo, kAlbedoRange, "--ir-albedo");
  check(m.density_g_cm3, kDensityRange, "--density-g-cm3");
  check(m.friction, kFrictionRange, "--friction");
  check(m.restitution, kRestitutionRange, "--restitution");
}

// A generated ring's class name also names its mesh file and stands
// unquoted in its object.yaml, so it keeps to characters that are safe in
// both, and is no word YAML reads as empty.
void check_ring_class_name(const std::string& n) {
  const auto safe = [](unsigned char c) { return std::isalnum(c) || c == '_' || c == '-' || c == '.'; };
  bool ok = !n.empty() && n.size() <= 64 && (std::isalnum(static_cast<unsigned char>(n[0])) || n[0] == '_');
  for (const char c : n) ok = ok && safe(static_cast<unsigned char>(c));
  if (ok && n != "null" && n != "Null" && n != "NULL") return;
  throw make_error("ring", "class name '" + n + "' is not a plain name",
                   "Use up to 64 letters, digits, '_', '-' and '.' (a letter, digit or '_' first), e.g. --name my_ring;"
                   " without --name the class is named after the --out folder");
}

}  // namespace

ObjectModel make_ring_model(const std::string& class_name, const RingParams& p, const RingMaterial& m) {
  check_ring_class_name(class_name);
  check_material(m);
  ObjectModel model;
  model.class_name = class_name;
  model.ring = p;
  model.ring->segments = ring_segments(p);
  model.mesh = make_ring_mesh(*model.ring);
  model.diameter_mm = mesh_diameter(model.mesh);
  model.volume_mm3 = mass_properties(model.mesh).volume_mm3;
  model.symmetries = ring_symmetries(p);
  model.ir_albedo = m.ir_albedo;
  model.density_g_cm3 = m.density_g_cm3;
  model.mass_g = m.density_g_cm3 * model.volume_mm3 / 1000.0;
  model.friction = m.friction;
  model.restitution = m.restitution;
  model.collision = CollisionMethod::RingSectors;
  model.collision_pieces = ring_collision_pieces(p);
  return model;
}

namespace {

std::string num(double v) {
  if (std::abs(v) < 1e-12) v = 0;
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.10g", v);
  return buf;
}

const char* method_name(CollisionMethod m) {
  switch (m) {
    case CollisionMethod::RingSectors: return "ring_sectors";
    case CollisionMethod::Hacd: return "hacd";
    case CollisionMethod::ConvexHull: return "convex_hull";
  }
  return "hacd";
}

}  // namespace

std::string object_yaml(const ObjectModel& model, const std::string& mesh_file, const std::string& command) {
  std::ostringstream y;
  y << "# binpick object model. Made by:\n#   " << command << "\n";
  y << "class_name: " << model.class_name << "\n";
  y << "mesh: " << mesh_file << "   # mm, origin at the centre, z along the ring axis\n";
  if (model.ring) {
    const RingParams& r = *model.ring;
    y << "shape:\n";
    y << "  type: ring\n";
    y << "  outer_mm: " << num(r.outer_mm) << "   # across flats for an n-gon, diameter when round\n";
    y << "  inner_mm: " << num(r.inner_mm) << "   # round hole diameter\n";
    y << "  height_mm: " << num(r.height_mm) << "\n";
    y << "  sides: " << r.sides << "   # 0 = round\n";
    y << "  segments: " << r.segments << "   # angular samples of the mesh\n";
  }
  const Eigen::AlignedBox3d box = mesh_bbox(model.mesh);
  y << "diameter_mm: " << num(model.diameter_mm) << "   # max vertex distance (BOP)\n";
  y << "volume_mm3: " << num(model.volume_mm3) << "\n";
  y << "bbox_min_mm: [" << num(box.min().x()) << ", " << num(box.min().y()) << ", " << num(box.min().z()) << "]\n";
  y << "bbox_size_mm: [" << num(box.sizes().x()) << ", " << num(box.sizes().y()) << ", "
    << num(box.sizes().z()) << "]\n";
  y << "# BOP models_info form: 4x4 row-major, translation in mm; identity excluded.\n";
  y << "symmetries_discrete:\n";
  if (model.symmetries.discrete.empty()) y << "  []\n";
  for (const auto& T : model.symmetries.discrete) {
    y << "  - [";
    for (int i = 0; i < 16; ++i) y << (i ? ", " : "") << num(T(i / 4, i % 4));
    y << "]\n";
  }
  y << "symmetries_continuous:\n";
  if (model.symmetries.continuous.empty()) y << "  []\n";
  for (const auto& c : model.symmetries.continuous)
    y << "  - {axis: [" << num(c.axis.x()) << ", " << num(c.axis.y()) << ", " << num(c.axis.z())
      << "], offset: [" << num(c.offset_mm.x()) << ", " << num(c.offset_mm.y()) << ", " << num(c.offset_mm.z())
      << "]}\n";
  y << "material:\n";
  y << "  ir_albedo: " << num(model.ir_albedo) << "   # diffuse reflectance at 850 nm, [0, 1]\n";
  y << "physics:\n";
  y << "  density_g_cm3: " << num(model.density_g_cm3) << "\n";
  y << "  mass_g: " << num(model.mass_g) << "   # density * volume\n";
  y << "  friction: " << num(model.friction) << "\n";
  y << "  restitution: " << num(model.restitution) << "\n";
  y << "  collision: " << method_name(model.collision) << "   # ring_sectors | hacd | convex_hull\n";
  y << "  collision_pieces: " << model.collision_pieces << "\n";
  return y.str();
}

namespace {

Eigen::Vector3d vec3(const std::vector<double>& v) { return {v[0], v[1], v[2]}; }

// A declared symmetry must map the mesh onto itself: one that does not
// makes MSSD, MSPD and ADD-S wrong for every pose of the object. 1 % of the
// diameter leaves room for a round mesh's chords and an export's rounding,
// and none for a wrong angle (a hex ring turned 30 or 90 deg is 3.5 mm off).
void check_symmetries(const ObjectModel& m, YamlMap& y) {
  const double tol = 0.01 * m.diameter_mm;
  const std::vector<SymmetryMismatch> off = symmetries_off_mesh(m.mesh, m.symmetries, tol);
  if (off.empty()) return;
  char msg[200];
  std::snprintf(msg, sizeof msg, "entry %zu moves the mesh off itself by up to %.2f mm (more than 1 %% of its "
                "diameter, %.2f mm): it is no symmetry of the mesh", off[0].index, off[0].error_mm, tol);
  throw make_error(y.where(off[0].continuous ? "symmetries_continuous" : "symmetries_discrete"), msg,
                   "Fix the entry or remove it; `binpick model ring` writes a ring's own");
}

}  // namespace

std::vector<SymmetryMismatch> symmetries_off_mesh(const Mesh& mesh, const Symmetries& s, double tol_mm) {
  std::vector<SymmetryMismatch> out;
  for (size_t k = 0; k < s.discrete.size(); ++k) {
    Isometry3 T;
    T.matrix() = s.discrete[k];
    const double err = symmetry_error_mm(mesh, T);
    if (err > tol_mm) out.push_back({false, k, err});
  }
  for (size_t k = 0; k < s.continuous.size(); ++k) {
    const ContinuousSymmetry& c = s.continuous[k];
    double worst = 0;
    for (const double angle : {1.0, 2.5, 4.0}) {
      const Isometry3 T = Eigen::Translation3d(c.offset_mm) * Eigen::AngleAxisd(angle, c.axis.normalized()) *
                          Eigen::Translation3d(-c.offset_mm);
      worst = std::max(worst, symmetry_error_mm(mesh, T));
    }
    if (worst > tol_mm) out.push_back({true, k, worst});
  }
  return out;
}

ObjectModel load_object_model(const fs::path& dir_or_yaml) {
  std::error_code ec;
  const fs::path yaml = fs::is_directory(dir_or_yaml, ec) ? dir_or_yaml / "object.yaml" : dir_or_yaml;
  const bool found = fs::is_regular_file(yaml, ec);
  if (ec && ec != std::errc::no_such_file_or_directory)  // e.g. a folder this user may not read
    throw make_error(yaml.string(), "cannot read the object model: " + ec.message(), "Check the folder's permissions");
  if (!found)
    throw make_error(yaml.string(), "object model not found",
                     "An object is a folder with object.yaml and a mesh; make rings with `binpick model ring`");
  YamlMap y = YamlMap::load_file(yaml);
  ObjectModel m;
  m.yaml_path = yaml;
  m.class_name = y.string("class_name", std::nullopt);
  if (m.class_name.empty()) throw make_error(y.where("class_name"), "must not be empty", "");
  // Datasets write it one per line (Darknet's obj.names, PLY headers).
  for (const char c : m.class_name)
    if (std::iscntrl(static_cast<unsigned char>(c)))
      throw make_error(y.where("class_name"), "must be one line of text, without tabs or control characters",
                       "Give the class a plain name, e.g. class_name: my_ring");
  const std::string mesh_file = y.string("mesh", std::nullopt);
  m.mesh_path = yaml.parent_path() / mesh_file;
  // CAD and ROS tools often export in metres; binpick works in mm.
  const std::map<std::string, double> units = {{"mm", 1.0}, {"cm", 10.0}, {"m", 1000.0}, {"inch", 25.4}};
  const std::string unit = y.string("mesh_units", std::string("mm"));
  if (!units.count(unit))
    throw make_error(y.where("mesh_units"), "unknown unit '" + unit + "'", "Use mm, cm, m or inch");
  if (y.has("shape")) {
    YamlMap s = y.map("shape");
    const std::string type = s.string("type", std::nullopt);
    if (type != "ring") throw make_error(s.where("type"), "unknown shape type '" + type + "'", "Use: ring");
    RingParams r;
    r.outer_mm = s.number("outer_mm", std::nullopt, NumberRange::positive());
    r.inner_mm = s.number("inner_mm", std::nullopt, NumberRange::positive());
    r.height_mm = s.number("height_mm", std::nullopt, NumberRange::positive());
    r.sides = static_cast<int>(s.integer("sides", std::nullopt, 0, 64));
    r.segments = static_cast<int>(s.integer("segments", 0, 0, 4096));
    try {
      validate_ring(r);
    } catch (const Error& e) {
      throw make_error(s.where("outer_mm"), e.what(), "");
    }
    m.ring = r;
  }
  m.mesh = load_mesh(m.mesh_path, units.at(unit));
  const MassProperties mp = mass_properties(m.mesh);
  if (mp.volume_mm3 < 0)
    throw make_error(m.mesh_path.string(), "mesh faces point inwards (negative volume)",
                     "Flip the face orientation when exporting");
  m.volume_mm3 = mp.volume_mm3;
  m.diameter_mm = mesh_diameter(m.mesh);
  if (y.has("diameter_mm")) {
    const double d = y.number("diameter_mm", std::nullopt, NumberRange::positive());
    if (std::abs(d - m.diameter_mm) > 1e-3 * m.diameter_mm + 1e-3)
      throw make_error(y.where("diameter_mm"),
                       "says " + num(d) + " mm but the mesh's diameter is " + num(m.diameter_mm) + " mm",
                       "Remove the key (it is computed) or fix the mesh");
  }
  // Derived facts written for readers; accepted but recomputed.
  y.number("volume_mm3", 0.0);
  y.numbers("bbox_min_mm", std::vector<double>{0, 0, 0}, 3);
  y.numbers("bbox_size_mm", std::vector<double>{0, 0, 0}, 3);

  for (YamlMap e : y.list_of_maps("symmetries_continuous", false)) {
    ContinuousSymmetry c;
    c.axis = vec3(e.numbers("axis", std::nullopt, 3));
    if (c.axis.norm() < 1e-9) throw make_error(e.where("axis"), "axis must not be zero", "");
    c.axis.normalize();
    c.offset_mm = vec3(e.numbers("offset", std::vector<double>{0, 0, 0}, 3));
    m.symmetries.continuous.push_back(c);
  }
  for (const auto& flat : y.list_of_number_lists("symmetries_discrete", 16)) {
    Eigen::Matrix4d T;
    for (int i = 0; i < 16; ++i) T(i / 4, i % 4) = flat[i];
    const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
    if ((R * R.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-6 || R.determinant() < 0)
      throw make_error(y.where("symmetries_discrete"), "an entry is not a rigid transform (rotation + mm)",
                       "Write row-major 4x4 matrices as bop_toolkit does");
    m.symmetries.discrete.push_back(T);
  }
  check_symmetries(m, y);

  YamlMap mat = y.map("material");
  m.ir_albedo = mat.number("ir_albedo", 0.5, kAlbedoRange);

  YamlMap ph = y.map("physics");
  const bool has_density = ph.has("density_g_cm3"), has_mass = ph.has("mass_g");
  m.density_g_cm3 = ph.number("density_g_cm3", 1.0, kDensityRange);
  m.mass_g = m.density_g_cm3 * m.volume_mm3 / 1000.0;
  const double mass = ph.number("mass_g", m.mass_g, NumberRange::positive());
  if (has_mass) {
    if (has_density && std::abs(mass - m.mass_g) > 0.01 * m.mass_g)
      throw make_error(ph.where("mass_g"),
                       "disagrees with density_g_cm3 * volume (" + num(m.mass_g) + " g)",
                       "Give only one of mass_g and density_g_cm3, or make them agree");
    m.mass_g = mass;
    m.density_g_cm3 = mass * 1000.0 / m.volume_mm3;
  }
  m.friction = ph.number("friction", 0.5, kFrictionRange);
  m.restitution = ph.number("restitution", 0.1, kRestitutionRange);
  const std::string method = ph.string("collision", m.ring ? "ring_sectors" : "hacd");
  if (method == "ring_sectors") {
    if (!m.ring)
      throw make_error(ph.where("collision"), "ring_sectors needs a `shape: {type: ring, ...}` section",
                       "Use hacd for arbitrary CAD");
    m.collision = CollisionMethod::RingSectors;
  } else if (method == "hacd") {
    m.collision = CollisionMethod::Hacd;
  } else if (method == "convex_hull") {
    m.collision = CollisionMethod::ConvexHull;
  } else {
    throw make_error(ph.where("collision"), "unknown method '" + method + "'",
                     "Use ring_sectors, hacd or convex_hull");
  }
  m.collision_pieces = static_cast<int>(
      ph.integer("collision_pieces", m.ring ? ring_collision_pieces(*m.ring) : 0, 0, 512));
  if (m.collision == CollisionMethod::RingSectors && m.collision_pieces == 0)
    m.collision_pieces = ring_collision_pieces(*m.ring);
  y.finish();
  return m;
}

}  // namespace binpick
