#pragma once
// The pile: CAD objects dropped into a bin and settled with Bullet. Bullet
// appears only in sim/physics/*.cpp; this header speaks mm and Eigen.
//
// World frame: origin at the centre of the bin floor's top surface, z up,
// x along the bin's long side. Object poses are T_world_obj in mm.
#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/model/object_model.hpp"
#include "pipeline/types/pose.hpp"

namespace binpick::physics {

struct BinSpec {
  double inner_x_mm = 260;       // inner length
  double inner_y_mm = 200;       // inner width
  double wall_height_mm = 100;   // above the floor's top surface
  double wall_thickness_mm = 10;
  double floor_thickness_mm = 10;
  double friction = 0.5;
  double restitution = 0.1;
};

struct PhysicsParams {
  // Fixed substep. 60 Hz lets 5 mm rings sink into the floor. At 240 Hz a
  // lone ring rests at h/2 within 0.001 mm, but 30-ring piles jitter and
  // take longer to come to rest (1 of 8 not within 10 s); 480 Hz settles all.
  double substep_hz = 480;
  int solver_iterations = 20;
  double collision_margin_mm = 0.2;  // pieces are shrunk by it, so contact is at the true surface
  int wave_size = 10;                // objects spawned per wave
  double spawn_gap_mm = 5;           // clearance between spawned bounding spheres
  double wave_interval_s = 0.2;      // simulated time between waves
  // "At rest": speeds below these, held this long. Bullet's own sleeping
  // thresholds are 8 mm/s and 57 deg/s at this scale; these are stricter.
  double rest_linear_mm_s = 10;
  double rest_angular_deg_s = 10;
  double rest_hold_s = 0.2;
  double max_settle_s = 10;          // give up (and report) after this
  double linear_damping = 0.05;
  double angular_damping = 0.1;
  bool ccd = true;                   // continuous collision detection for fast, thin parts
};

struct ObjectState {
  int id = -1;
  int model_index = -1;
  std::string class_name;
  Isometry3 T_world_obj = Isometry3::Identity();
  bool at_rest = false;
  bool in_bin = false;  // centre of mass over the floor, inside the walls
};

struct SettleReport {
  bool settled = false;        // all objects at rest before max_settle_s
  double sim_time_s = 0;       // simulated time of this call
  int64_t steps = 0;
  std::vector<int> left_bin;     // ids of objects that are not in the bin
  std::vector<int> not_at_rest;  // ids still moving when the call gave up
};

// How far a drop() has got: objects spawned of all it drops, and the
// simulated time so far, falling and settling.
struct DropProgress {
  int spawned = 0, total = 0;
  double sim_time_s = 0;
  bool settling = false;  // every object spawned; waiting for the pile to rest
};

class Pile {
 public:
  Pile(const BinSpec& bin, const PhysicsParams& params, std::vector<ObjectModel> models);
  ~Pile();
  Pile(const Pile&) = delete;
  Pile& operator=(const Pile&) = delete;

  // Spawns one object per entry (an index into the models) above the bin at
  // seeded random positions and orientations, in waves whose bounding spheres
  // do not overlap, then settles. Ids continue from earlier calls.
  // `on_progress`, if given, hears after each wave and each simulated second
  // of the settling (a large pile takes minutes); it changes nothing.
  SettleReport drop(const std::vector<int>& model_indices, uint64_t seed,
                    const std::function<void(const DropProgress&)>& on_progress = {});

  // Adds one object at a given pose, without settling (tests, fixtures).
  int place(int model_index, const Isometry3& T_world_obj);
  // A static vertical cylinder standing on the floor (tests, fixtures).
  void add_peg(const Eigen::Vector2d& center_mm, double radius_mm, double height_mm);

  SettleReport settle();
  // Steps for a fixed simulated time, whatever moves (tests of jitter).
  void simulate(double seconds);
  // Takes one object out and re-settles the rest: the pick loop.
  SettleReport remove(int id);

  std::vector<ObjectState> objects() const;
  const BinSpec& bin() const;
  const PhysicsParams& params() const;
  const std::vector<ObjectModel>& models() const;

  // Deepest contact between any two bodies (Bullet's narrow phase), mm >= 0.
  double max_penetration_mm();
  // Number of convex pieces in a model's collision shape.
  int collision_pieces(int model_index) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Convex pieces of a model's collision shape, as point sets in the object
// frame (mm). Rings: one sector prism per piece. Other CAD: HACD convex
// decomposition (a plain convex hull only when the part is convex).
std::vector<std::vector<Eigen::Vector3d>> convex_pieces(const ObjectModel& model);

}  // namespace binpick::physics
