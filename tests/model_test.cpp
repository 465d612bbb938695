// Object models: the generated rings against their closed forms, symmetries
// that map the mesh onto itself, and mesh loading errors.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <limits>
#include <set>
#include <unistd.h>

#include "pipeline/model/object_model.hpp"
#include "pipeline/types/error.hpp"
#include "tests/scratch_dir.hpp"

using namespace binpick;
namespace fs = std::filesystem;

namespace {

const RingParams kHex{45, 30, 5, 6, 0};
const RingParams kCircular{70, 55, 10, 0, 0};

fs::path temp_dir(const std::string& name) {
  fs::path d = binpick::test::scratch_root("model_test") / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

void write(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

// Every vertex, mapped by T, lands on some vertex of the mesh.
bool maps_onto_itself(const Mesh& mesh, const Eigen::Matrix4d& T) {
  for (const auto& v : mesh.vertices) {
    const Eigen::Vector3d w = T.topLeftCorner<3, 3>() * v + T.topRightCorner<3, 1>();
    bool found = false;
    for (const auto& u : mesh.vertices)
      if ((u - w).norm() < 1e-6) {
        found = true;
        break;
      }
    if (!found) return false;
  }
  return true;
}

}  // namespace

TEST(Ring, HexMeshIsWatertightAndMatchesFormulas) {
  const Mesh m = make_ring_mesh(kHex);
  EXPECT_TRUE(is_watertight(m));
  const MassProperties mp = mass_properties(m);
  // Hexagon of apothem 22.5: area 2*sqrt(3)*a^2; minus the 30 mm hole.
  const double ideal = (2 * std::sqrt(3.0) * 22.5 * 22.5 - M_PI * 15 * 15) * 5;
  EXPECT_NEAR(ring_ideal_volume(kHex), ideal, 1e-9);
  EXPECT_NEAR(mp.volume_mm3, ideal, 2e-3 * ideal);  // the hole is a 72-gon
  // Exact for the polygonal hole: hexagon minus a regular 72-gon inscribed in r = 15.
  const int n = ring_segments(kHex);
  EXPECT_EQ(n, 72);
  const double polygon_hole = 0.5 * n * 15 * 15 * std::sin(2 * M_PI / n);
  EXPECT_NEAR(mp.volume_mm3, (2 * std::sqrt(3.0) * 22.5 * 22.5 - polygon_hole) * 5, 1e-6);
  EXPECT_NEAR(mp.centroid_mm.norm(), 0.0, 1e-9);
  // Diameter: corner to opposite corner (45 / cos 30 deg), top to bottom.
  const double d = std::hypot(45 / std::cos(M_PI / 6), 5.0);
  EXPECT_NEAR(mesh_diameter(m), d, 1e-9);
  EXPECT_NEAR(ring_ideal_diameter(kHex), d, 1e-12);
  const auto box = mesh_bbox(m);
  EXPECT_NEAR(box.sizes().y(), 45, 1e-9);
  EXPECT_NEAR(box.sizes().z(), 5, 1e-12);
}

TEST(Ring, CircularMeshIsWatertightAndMatchesFormulas) {
  const Mesh m = make_ring_mesh(kCircular);
  EXPECT_TRUE(is_watertight(m));
  const double ideal = M_PI * (35 * 35 - 27.5 * 27.5) * 10;
  EXPECT_NEAR(mass_properties(m).volume_mm3, ideal, 1e-3 * ideal);
  EXPECT_NEAR(mesh_diameter(m), std::hypot(70.0, 10.0), 1e-9);
  // Inertia about the axis of a thick-walled tube: m/2 (R^2 + r^2) (unit density).
  const double I_zz = 0.5 * ideal * (35 * 35 + 27.5 * 27.5);
  const Eigen::Matrix3d I = mass_properties(m).inertia_unit_density;
  EXPECT_NEAR(I(2, 2), I_zz, 2e-3 * I_zz);
}

TEST(Ring, HexSymmetriesAreTheDihedralGroupAndMapTheMeshOntoItself) {
  const Symmetries s = ring_symmetries(kHex);
  EXPECT_TRUE(s.continuous.empty());
  ASSERT_EQ(s.discrete.size(), 11u);  // D6 has 12 elements; identity excluded
  const Mesh m = make_ring_mesh(kHex);
  int flips = 0;
  for (const auto& T : s.discrete) {
    EXPECT_TRUE(maps_onto_itself(m, T));
    EXPECT_NEAR(T.block(0, 0, 3, 3).determinant(), 1.0, 1e-12);
    EXPECT_FALSE(T.isIdentity(1e-9));
    flips += T(2, 2) < 0;
  }
  EXPECT_EQ(flips, 6);
  // Not a symmetry: 30 degrees about z.
  Eigen::Matrix4d R30 = Eigen::Matrix4d::Identity();
  R30.topLeftCorner<3, 3>() = Eigen::AngleAxisd(M_PI / 6, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  EXPECT_FALSE(maps_onto_itself(m, R30));
}

TEST(Ring, CircularSymmetriesAreContinuousPlusFlip) {
  const Symmetries s = ring_symmetries(kCircular);
  ASSERT_EQ(s.continuous.size(), 1u);
  EXPECT_TRUE(s.continuous[0].axis.isApprox(Eigen::Vector3d::UnitZ()));
  EXPECT_TRUE(s.continuous[0].offset_mm.isZero());
  ASSERT_EQ(s.discrete.size(), 1u);
  const Mesh m = make_ring_mesh(kCircular);
  EXPECT_TRUE(maps_onto_itself(m, s.discrete[0]));
  // The continuous symmetry maps the mesh onto itself at its sampling step.
  Eigen::Matrix4d Rk = Eigen::Matrix4d::Identity();
  Rk.topLeftCorner<3, 3>() =
      Eigen::AngleAxisd(2 * M_PI * 7 / ring_segments(kCircular), Eigen::Vector3d::UnitZ()).toRotationMatrix();
  EXPECT_TRUE(maps_onto_itself(m, Rk));
}

TEST(Ring, BadDimensionsAreClearErrors) {
  auto message = [](RingParams p) {
    try {
      make_ring_mesh(p);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message({-45, 30, 5, 6, 0}).find("--outer-mm must be a positive"), std::string::npos);
  EXPECT_NE(message({45, 30, 0, 6, 0}).find("--height-mm"), std::string::npos);
  EXPECT_NE(message({30, 30, 5, 6, 0}).find("must be smaller than --outer-mm"), std::string::npos);
  EXPECT_NE(message({30, 45, 5, 0, 0}).find("must be smaller than --outer-mm"), std::string::npos);
  EXPECT_NE(message({45, 30, 5, 2, 0}).find("--sides"), std::string::npos);
  // --segments 4096, the largest it takes, rounds to the step below it, not above
  // (a hex ring's 4104 failed this very check).
  EXPECT_EQ(ring_segments({45, 30, 5, 6, 4096}), 4092);
  EXPECT_EQ(message({45, 30, 5, 6, 4096}), "no error");
  // A huge size reads as one, not as 300 digits.
  EXPECT_NE(message({45, 1e308, 5, 6, 0}).find("absurdly large"), std::string::npos);
  EXPECT_NE(message({45, 30, -1e300, 6, 0}).find("got -1e+300"), std::string::npos);
}

// `binpick model` refuses a material that object.yaml's loader would refuse,
// so it never writes a model that cannot be loaded. Before, --ir-albedo 1.5
// or --friction inf were written as given.
TEST(Ring, MaterialOutsideTheLoadersRangesIsRefused) {
  auto message = [](RingMaterial m) {
    try {
      make_ring_model("r", kHex, m);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  EXPECT_NE(message({1.5, 7.85, 0.5, 0.1}).find("ring: --ir-albedo must be >= 0 and <= 1, got 1.5"), std::string::npos);
  EXPECT_NE(message({0.5, inf, 0.5, 0.1}).find("--density-g-cm3 must be > 0 and <= 30, got inf"), std::string::npos);
  EXPECT_NE(message({0.5, 0, 0.5, 0.1}).find("--density-g-cm3 must be > 0"), std::string::npos);
  EXPECT_NE(message({0.5, 7.85, nan, 0.1}).find("--friction must be >= 0 and <= 10, got nan"), std::string::npos);
  EXPECT_NE(message({0.5, 7.85, 0.5, -0.1}).find("--restitution must be >= 0 and <= 1"), std::string::npos);
  // The range's ends are written and load again.
  const fs::path d = temp_dir("material_bounds");
  const ObjectModel m = make_ring_model("r", kHex, RingMaterial{1, 30, 10, 0});
  write(d / "r.ply", mesh_to_ply(m.mesh, "test"));
  write(d / "object.yaml", object_yaml(m, "r.ply", "test"));
  const ObjectModel l = load_object_model(d);
  EXPECT_DOUBLE_EQ(l.ir_albedo, 1);
  EXPECT_NEAR(l.density_g_cm3, 30, 1e-6);  // read back from mass_g (10 digits)
  EXPECT_DOUBLE_EQ(l.friction, 10);
  EXPECT_DOUBLE_EQ(l.restitution, 0);
}

// `binpick model ring --name` names the mesh file and writes the name
// unquoted into object.yaml: a name either loads back as given, or is
// refused before anything is written.
TEST(Ring, AClassNameThatIsNoPlainNameIsRefused) {
  for (const std::string bad : {"a: b", "x\ny", "#c", "null", "~", ".a", "-a", "a/b", "a b", "", "\xc3\x84"})
    EXPECT_THROW(make_ring_model(bad, kHex), Error) << bad;
  EXPECT_NO_THROW(make_ring_model(std::string(64, 'a'), kHex));
  EXPECT_THROW(make_ring_model(std::string(65, 'a'), kHex), Error);
  const fs::path d = temp_dir("class_names");
  for (const std::string good : {"my_ring", "x.y", "123", "true", "_a", "M8-nut"}) {
    const ObjectModel m = make_ring_model(good, kHex);
    write(d / (good + ".ply"), mesh_to_ply(m.mesh, "test"));
    write(d / "object.yaml", object_yaml(m, good + ".ply", "test"));
    EXPECT_EQ(load_object_model(d).class_name, good);
  }
  // A hand-written object.yaml may quote any name, but not one of two lines:
  // datasets write class names one per line (obj.names, PLY headers).
  write(d / "object.yaml", "class_name: \"hex ring: M8\"\nmesh: _a.ply\n");
  EXPECT_EQ(load_object_model(d).class_name, "hex ring: M8");
  write(d / "object.yaml", "class_name: \"hex\\nring\"\nmesh: _a.ply\n");
  const std::string m = binpick::test::error_of([&] { load_object_model(d); });
  EXPECT_NE(m.find("object.yaml:1:13: class_name: must be one line"), std::string::npos) << m;
}

TEST(ObjectModel, GeneratedYamlRoundTrips) {
  const fs::path d = temp_dir("roundtrip");
  const ObjectModel m = make_ring_model("hex_ring", kHex);
  write(d / "hex_ring.ply", mesh_to_ply(m.mesh, "test"));
  write(d / "object.yaml", object_yaml(m, "hex_ring.ply", "test"));
  const ObjectModel l = load_object_model(d);
  EXPECT_EQ(l.class_name, "hex_ring");
  EXPECT_NEAR(l.diameter_mm, m.diameter_mm, 1e-5);
  EXPECT_NEAR(l.volume_mm3, m.volume_mm3, 1e-2);
  EXPECT_NEAR(l.mass_g, m.mass_g, 1e-3);
  ASSERT_EQ(l.symmetries.discrete.size(), 11u);
  for (size_t i = 0; i < 11; ++i) EXPECT_TRUE(l.symmetries.discrete[i].isApprox(m.symmetries.discrete[i], 1e-9));
  ASSERT_TRUE(l.ring.has_value());
  EXPECT_EQ(l.ring->sides, 6);
  EXPECT_EQ(l.collision, CollisionMethod::RingSectors);
  EXPECT_EQ(l.collision_pieces, m.collision_pieces);
}

TEST(ObjectModel, CommittedRingsMatchTheirCommand) {
  // assets/objects/*/ were made by assets/objects/make.sh; regenerate and compare.
  for (const auto& [name, p] : {std::pair{"hex_ring", kHex}, std::pair{"circular_ring", kCircular}}) {
    const ObjectModel committed = load_object_model(fs::path(BINPICK_SOURCE_DIR) / "assets/objects" / name);
    const ObjectModel fresh = make_ring_model(name, p);
    EXPECT_EQ(committed.mesh.vertices.size(), fresh.mesh.vertices.size()) << name;
    EXPECT_NEAR(committed.diameter_mm, fresh.diameter_mm, 1e-5) << name;
    EXPECT_NEAR(committed.volume_mm3, fresh.volume_mm3, 1e-2) << name;
    EXPECT_EQ(committed.symmetries.discrete.size(), fresh.symmetries.discrete.size()) << name;
    EXPECT_EQ(committed.symmetries.continuous.size(), fresh.symmetries.continuous.size()) << name;
  }
}

TEST(ObjectModel, AnyAssimpMeshWorksWithItsOwnYaml) {
  // An STL cube (12 triangles, per-face normals) loads welded and watertight.
  const fs::path d = temp_dir("stl");
  const char* cube_obj =
      "v 0 0 0\nv 10 0 0\nv 10 20 0\nv 0 20 0\nv 0 0 30\nv 10 0 30\nv 10 20 30\nv 0 20 30\n"
      "f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n";
  write(d / "box.obj", cube_obj);
  write(d / "object.yaml", "class_name: box\nmesh: box.obj\nphysics:\n  mass_g: 12\n  collision: convex_hull\n");
  const ObjectModel m = load_object_model(d / "object.yaml");
  EXPECT_EQ(m.mesh.vertices.size(), 8u);
  EXPECT_TRUE(is_watertight(m.mesh));
  EXPECT_NEAR(m.volume_mm3, 6000, 1e-9);
  EXPECT_NEAR(m.diameter_mm, std::sqrt(100.0 + 400 + 900), 1e-9);
  EXPECT_NEAR(m.mass_g, 12, 1e-12);
  EXPECT_NEAR(m.density_g_cm3, 2.0, 1e-12);
  EXPECT_EQ(m.collision, CollisionMethod::ConvexHull);
}

// A part exported in metres (the 10 x 20 x 30 mm box above, as CAD and ROS
// tools often write it) is refused with the key that reads it, and loads
// with `mesh_units: m` as the same box in mm.
TEST(ObjectModel, AMeshInMetresIsRefusedAndReadWithItsUnit) {
  const fs::path d = temp_dir("metres");
  write(d / "box.obj",
        "v 0 0 0\nv 0.01 0 0\nv 0.01 0.02 0\nv 0 0.02 0\nv 0 0 0.03\nv 0.01 0 0.03\nv 0.01 0.02 0.03\nv 0 0.02 0.03\n"
        "f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n");
  const std::string yaml = "class_name: box\nmesh: box.obj\nphysics:\n  mass_g: 12\n  collision: convex_hull\n";
  write(d / "object.yaml", yaml);
  const std::string e = binpick::test::error_of([&] { load_object_model(d); });
  EXPECT_NE(e.find((d / "box.obj").string() + ": mesh is only 0.030000 mm across: too small to pick"),
            std::string::npos) << e;
  EXPECT_NE(e.find("set `mesh_units: m` in its object.yaml"), std::string::npos) << e;
  write(d / "object.yaml", yaml + "mesh_units: m\n");
  const ObjectModel m = load_object_model(d);  // within assimp's float vertices (0.03 m is 29.9999993 mm)
  EXPECT_NEAR(m.volume_mm3, 6000, 1e-3);
  EXPECT_NEAR(m.diameter_mm, std::sqrt(100.0 + 400 + 900), 1e-5);
  EXPECT_NEAR(mesh_bbox(m.mesh).max().z(), 30, 1e-5);
  write(d / "object.yaml", yaml + "mesh_units: ft\n");
  const std::string unit = binpick::test::error_of([&] { load_object_model(d); });
  EXPECT_NE(unit.find("object.yaml:6:13: mesh_units: unknown unit 'ft'. Use mm, cm, m or inch"), std::string::npos)
      << unit;
}

// Each bad mesh gives an Error that names the file.
class BadMesh : public ::testing::TestWithParam<std::tuple<std::string, std::string, std::string>> {};

TEST_P(BadMesh, IsAClearErrorNamingTheFile) {
  const auto& [file, content, expected] = GetParam();
  const fs::path d = temp_dir("bad");
  const fs::path p = d / file;
  if (!content.empty()) write(p, content);
  try {
    load_mesh(p);
    FAIL() << "no error for " << file;
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(p.string()), std::string::npos) << msg;
    EXPECT_NE(msg.find(expected), std::string::npos) << msg;
  }
}

INSTANTIATE_TEST_SUITE_P(
    Cases, BadMesh,
    ::testing::Values(
        std::make_tuple("missing.ply", "", "not found"),
        std::make_tuple("garbage.ply", "this is not a mesh \x01\x02\x03", "cannot read mesh"),
        std::make_tuple("empty.obj", "# nothing\n", "cannot read mesh"),
        std::make_tuple("nan.obj", "v 0 0 0\nv 1 0 0\nv nan 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n",
                        "not finite"),
        std::make_tuple("flat.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n", "degenerate"),
        std::make_tuple("huge.obj", "v 0 0 0\nv 20000 0 0\nv 0 20000 0\nv 0 0 20000\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
                        "absurdly large"),
        std::make_tuple("metres.obj", "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0 0 0.05\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
                        "too small to pick")),
    [](const auto& info) { return fs::path(std::get<0>(info.param)).stem().string(); });

TEST(ObjectModel, YamlErrorsNameFileAndKey) {
  const fs::path d = temp_dir("yaml");
  const ObjectModel m = make_ring_model("hex_ring", kHex);
  write(d / "hex_ring.ply", mesh_to_ply(m.mesh, ""));
  write(d / "object.yaml", "class_name: hex_ring\nmesh: hex_ring.ply\nphysics:\n  fricton: 0.5\n");
  try {
    load_object_model(d);
    FAIL();
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("object.yaml:4:3: physics.fricton: unknown key"), std::string::npos) << msg;
  }
  // A plain convex hull of a ring would fill its hole: refused later by physics,
  // but a ring shape without ring_sectors is fine; a missing mesh names the mesh.
  write(d / "object.yaml", "class_name: x\nmesh: nope.ply\n");
  try {
    load_object_model(d);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("nope.ply"), std::string::npos);
  }
}

// Known answers: a box moved 1 mm along x is 1 mm off itself (a corner
// vertex, 1 mm outside its face); a hex ring's own symmetries are 0 off; a
// hex ring turned 90 deg puts a corner (22.5 / cos 30 deg from the axis)
// over the middle of a flat (22.5 mm): 3.481 mm off.
TEST(Mesh, SymmetryErrorKnownAnswers) {
  const Mesh box = make_box_mesh({-1, -2, 0}, {3, 2, 5});
  EXPECT_NEAR(symmetry_error_mm(box, Isometry3(Eigen::Translation3d(1, 0, 0))), 1.0, 1e-12);
  EXPECT_NEAR(symmetry_error_mm(box, Isometry3::Identity()), 0.0, 1e-12);
  const ObjectModel hex = make_ring_model("hex_ring", kHex);
  for (const Eigen::Matrix4d& S : hex.symmetries.discrete) {
    Isometry3 T;
    T.matrix() = S;
    EXPECT_LT(symmetry_error_mm(hex.mesh, T), 1e-5);
  }
  const Isometry3 quarter(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()));
  EXPECT_NEAR(symmetry_error_mm(hex.mesh, quarter, 1 << 20), 22.5 / std::cos(M_PI / 6) - 22.5, 1e-6);
}

// A symmetry in object.yaml that is none (a wrong angle, a continuous one on
// a hex ring) is refused with the key and how far off it is. Before, it was
// taken as given and every symmetry-aware score of the object was wrong.
TEST(ObjectModel, ADeclaredSymmetryThatIsNoneIsRefused) {
  const fs::path d = temp_dir("wrong_symmetry");
  const ObjectModel m = make_ring_model("hex_ring", kHex);
  write(d / "hex_ring.ply", mesh_to_ply(m.mesh, ""));
  auto message = [&](const std::string& symmetries) {
    write(d / "object.yaml", "class_name: hex_ring\nmesh: hex_ring.ply\n" + symmetries);
    try {
      load_object_model(d);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  const std::string quarter =
      message("symmetries_discrete:\n  - [0, -1, 0, 0, 1, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]\n");
  EXPECT_NE(quarter.find("object.yaml:4:3: symmetries_discrete: entry 0 moves the mesh off itself by up to 3.48 mm"),
            std::string::npos)
      << quarter;
  const std::string round = message("symmetries_continuous:\n  - {axis: [0, 0, 1], offset: [0, 0, 0]}\n");
  EXPECT_NE(round.find("symmetries_continuous: entry 0 moves the mesh off itself"), std::string::npos) << round;
  EXPECT_EQ(message("symmetries_discrete:\n  - [-0.5, -0.8660254038, 0, 0, 0.8660254038, -0.5, 0, 0, 0, 0, 1, 0, 0, 0, "
                    "0, 1]\n"),
            "no error");  // 120 deg: one of the hex ring's own
}

TEST(Mesh, BoxIsWatertightWithItsVolume) {
  const Mesh b = make_box_mesh({-1, -2, 0}, {3, 2, 5});
  EXPECT_TRUE(is_watertight(b));
  EXPECT_NEAR(mass_properties(b).volume_mm3, 4 * 4 * 5, 1e-9);  // positive: faces point outwards
  Mesh two = b;
  append(two, make_box_mesh({10, 10, 10}, {11, 11, 11}));
  EXPECT_TRUE(is_watertight(two));
  EXPECT_NEAR(mass_properties(two).volume_mm3, 81, 1e-9);
}
