#include "sim/fill.hpp"

#include <algorithm>
#include <cmath>
#include <unordered_map>

namespace flume {

Rng::Rng(std::uint64_t seed) {
  for (auto& w : s_) {
    seed += 0x9e3779b97f4a7c15ull;
    std::uint64_t z = seed;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    w = z ^ (z >> 31);
  }
}

std::uint64_t Rng::next() {
  auto rotl = [](std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); };
  const std::uint64_t result = rotl(s_[1] * 5, 7) * 9;
  const std::uint64_t t = s_[1] << 17;
  s_[2] ^= s_[0], s_[3] ^= s_[1], s_[1] ^= s_[2], s_[0] ^= s_[3];
  s_[2] ^= t;
  s_[3] = rotl(s_[3], 45);
  return result;
}

double Rng::uniform() { return double(next() >> 11) * 0x1.0p-53; }

State make_initial_state(const Model& model) {
  // Radii, largest first: big grains are the hardest to place.
  std::vector<double> radii;
  for (const auto& g : model.grains) radii.insert(radii.end(), std::size_t(g.count), 0.5 * g.diameter_m);
  std::stable_sort(radii.begin(), radii.end(), std::greater<>());

  const Vec3 lo = model.fill_lo_m, hi = model.fill_hi_m;
  // Sparse hash grid of placed grains; periodic axes wrap, so no overlap hides across them.
  const bool wrap[3] = {model.periodic.x, model.periodic.y, false};
  const double len[3] = {model.periodic.x_len_m, model.periodic.y_len_m, 0.0};
  int ncell[3];
  double cell[3];
  for (int a = 0; a < 3; ++a) {
    ncell[a] = wrap[a] ? std::max(1, int(std::floor(len[a] / (2.0 * model.r_max_m)))) : 0;
    cell[a] = wrap[a] ? len[a] / ncell[a] : 2.0 * model.r_max_m;
  }
  auto key = [](int a, int b, int c) { return (std::int64_t(a) * 1000003 + b) * 1000003 + c; };
  std::unordered_map<std::int64_t, std::vector<int>> grid;
  std::vector<Vec3> x;
  x.reserve(radii.size());
  Rng rng(model.seed);
  constexpr int max_tries = 20000;
  for (std::size_t g = 0; g < radii.size(); ++g) {
    const double r = radii[g];
    bool placed = false;
    for (int attempt = 0; attempt < max_tries && !placed; ++attempt) {
      // Smaller grains may come closer to the walls than the largest (not above the fill top).
      const double slack = model.r_max_m - r;
      Vec3 c;
      int ci[3];
      for (int a = 0; a < 3; ++a) {
        const double a_lo = lo[a] - (wrap[a] ? 0.0 : slack);
        const double a_hi = hi[a] + (wrap[a] || a == 2 ? 0.0 : slack);
        c[a] = a_lo + (a_hi - a_lo) * rng.uniform();
        ci[a] = int(std::floor(c[a] / cell[a]));
      }
      bool clear = true;
      for (int dx = -1; dx <= 1 && clear; ++dx)
        for (int dy = -1; dy <= 1 && clear; ++dy)
          for (int dz = -1; dz <= 1 && clear; ++dz) {
            int cc[3] = {ci[0] + dx, ci[1] + dy, ci[2] + dz};
            Vec3 shift = Vec3::Zero();
            for (int a = 0; a < 2; ++a) {
              if (!wrap[a]) continue;
              if (cc[a] < 0) cc[a] += ncell[a], shift[a] = -len[a];
              if (cc[a] >= ncell[a]) cc[a] -= ncell[a], shift[a] = len[a];
            }
            auto it = grid.find(key(cc[0], cc[1], cc[2]));
            if (it == grid.end()) continue;
            for (int o : it->second) {
              const double reach = r + radii[o];
              if ((c - (x[o] + shift)).squaredNorm() < reach * reach) {
                clear = false;
                break;
              }
            }
          }
      if (!clear) continue;
      grid[key(ci[0], ci[1], ci[2])].push_back(int(g));
      x.push_back(c);
      placed = true;
    }
    if (!placed)
      throw SceneError(model.source, "material",
                       "the grains do not fit in the fill region: placed " + std::to_string(g) + " of " +
                           std::to_string(radii.size()) + " before running out of room");
  }
  return make_state(model, x, radii);
}

}  // namespace flume
