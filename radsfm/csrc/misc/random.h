// Small, fast, seedable RNG (SplitMix64) for per-track sampling: one generator per track seeded
// from (seed, track index), so results do not depend on threading.
#pragma once

#include <cstdint>

namespace radsfm {

inline uint64_t splitmix64_next(uint64_t* state) {
  uint64_t z = (*state += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

inline uint64_t mix_seed(uint64_t seed, uint64_t index) {
  uint64_t s = seed ^ (0xD1B54A32D192ED03ULL * (index + 1));
  return splitmix64_next(&s);
}

struct SplitMix64 {
  uint64_t state;
  explicit SplitMix64(uint64_t seed) : state(seed) {}
  uint64_t next() { return splitmix64_next(&state); }
  // Uniform integer in [0, n), n > 0 (Lemire's multiply-shift; bias negligible for small n).
  uint64_t uniform_int(uint64_t n) {
    return static_cast<uint64_t>((static_cast<__uint128_t>(next()) * n) >> 64);
  }
  double uniform() { return (next() >> 11) * 0x1.0p-53; }
};

}  // namespace radsfm
