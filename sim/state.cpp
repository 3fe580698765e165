#include "sim/state.hpp"

#include <numbers>
#include <stdexcept>

namespace flume {

State make_state(const Model& model, const std::vector<Vec3>& x_m, const std::vector<double>& r_m) {
  if (x_m.size() != r_m.size()) throw std::invalid_argument("make_state: positions and radii differ in count");
  State s;
  const std::size_t n = x_m.size();
  s.x_m = x_m;
  s.r_m = r_m;
  // At rest: both half steps hold the velocity at t until initialize() evaluates the forces.
  s.v_half_m_s.assign(n, Vec3::Zero()), s.w_half_rad_s.assign(n, Vec3::Zero());
  s.v_half_prev_m_s = s.v_half_m_s, s.w_half_prev_rad_s = s.w_half_rad_s;
  s.x_next_m = s.x_m;
  s.inv_mass_kg.resize(n);
  s.inv_inertia_kg_m2.resize(n);
  s.id.resize(n);
  for (std::size_t p = 0; p < n; ++p) {
    const double r = r_m[p];
    const double m = model.density_kg_m3 * 4.0 / 3.0 * std::numbers::pi * r * r * r;
    s.inv_mass_kg[p] = 1.0 / m;
    s.inv_inertia_kg_m2[p] = 1.0 / (0.4 * m * r * r);  // solid sphere
    s.id[p] = GrainId(p);
  }
  s.step = 0;
  s.t_s = model.t_start_s();
  s.loads.force_n.assign(model.walls.size(), Vec3::Zero());
  return s;
}

std::vector<Vec3> State::velocities_m_s() const {
  std::vector<Vec3> v(size());
  for (std::size_t p = 0; p < v.size(); ++p) v[p] = velocity_m_s(Index(p));
  return v;
}

std::vector<Vec3> State::angular_velocities_rad_s() const {
  std::vector<Vec3> w(size());
  for (std::size_t p = 0; p < w.size(); ++p) w[p] = angular_velocity_rad_s(Index(p));
  return w;
}

std::size_t state_bytes(const State& s) {
  auto b = [](const auto& v) { return v.capacity() * sizeof(v[0]); };
  const ContactList& C = s.contacts;
  const WallPairList& W = s.wall_pairs;
  std::size_t rooms = 0;
  for (const ContactList::Chosen& part : C.chosen) rooms += b(part.near) + b(part.contact);
  for (const State::SumRoom& room : s.sum_rooms) rooms += b(room.force_n) + b(room.torque_nm);
  return rooms + b(s.x_m) + b(s.r_m) + b(s.inv_mass_kg) + b(s.inv_inertia_kg_m2) + b(s.id) + b(s.v_half_m_s) +
         b(s.w_half_rad_s) + b(s.x_next_m) + b(s.v_half_prev_m_s) + b(s.w_half_prev_rad_s) + b(s.x_at_build_m) +
         b(C.first) + b(C.j) + b(C.image) + b(C.near_first) + b(C.near) + b(C.contact) + b(C.near_of) +
         b(W.p) + b(W.wall) + b(W.shear) + b(W.force) +
         b(W.touching) + b(W.start);
}

}  // namespace flume
