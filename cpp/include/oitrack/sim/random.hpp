#pragma once
// Deterministic random numbers for the simulator: std::mt19937_64 with our
// own uniform / normal / Poisson / shuffle on top, so that a seed gives the
// same scenario with every standard library (std::normal_distribution and
// std::shuffle are implementation-defined) and every compiler (never two
// draws in the arguments of one call: their order is unspecified). No
// global state.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <random>
#include <utility>

namespace oitrack::sim {

/// SplitMix64 finaliser: decorrelates (seed, stream) pairs.
inline std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

/// Independent sub-streams of one scenario seed (trajectory, IMU noise,
/// biases, camera noise, …): changing how many numbers one part draws never
/// changes another part's numbers.
enum class Stream : std::uint64_t { Trajectory = 1, Bias = 2, ImuNoise = 3, Camera = 4, Spurious = 5, Shuffle = 6 };

class Rng {
 public:
  explicit Rng(std::uint64_t seed, std::uint64_t stream = 0)
      : eng_(splitmix64(splitmix64(seed) ^ splitmix64(stream * 0xD1B54A32D192ED03ull + 1))) {}
  Rng(std::uint64_t seed, Stream s) : Rng(seed, static_cast<std::uint64_t>(s)) {}

  std::uint64_t bits() { return eng_(); }
  /// Uniform in [0, 1) with 53 random bits.
  double uniform() { return static_cast<double>(eng_() >> 11) * 0x1.0p-53; }
  double uniform(double a, double b) { return a + (b - a) * uniform(); }
  /// Uniform integer in [0, n), n > 0, without modulo bias.
  std::uint64_t below(std::uint64_t n) {
    const std::uint64_t lim = (~std::uint64_t{0}) - ((~std::uint64_t{0}) % n);
    std::uint64_t x;
    do x = eng_();
    while (x >= lim);
    return x % n;
  }
  /// Standard normal (Marsaglia's polar method; the second value is cached).
  double normal() {
    if (have_spare_) {
      have_spare_ = false;
      return spare_;
    }
    double u, v, s;
    do {
      u = 2.0 * uniform() - 1.0;
      v = 2.0 * uniform() - 1.0;
      s = u * u + v * v;
    } while (s >= 1.0 || s == 0.0);
    const double m = std::sqrt(-2.0 * std::log(s) / s);
    spare_ = v * m;
    have_spare_ = true;
    return u * m;
  }
  double normal(double sigma) { return sigma * normal(); }
  /// Poisson(lambda): Knuth's product method for small lambda, a rounded
  /// normal approximation above 30 (spurious blobs never need more).
  int poisson(double lambda) {
    if (!(lambda > 0.0)) return 0;
    if (lambda > 30.0) {
      const double x = std::round(lambda + std::sqrt(lambda) * normal());
      return x < 0.0 ? 0 : static_cast<int>(x);
    }
    const double L = std::exp(-lambda);
    int k = 0;
    double p = uniform();
    while (p > L) {
      ++k;
      p *= uniform();
    }
    return k;
  }
  /// Fisher–Yates.
  template <class T>
  void shuffle(T* first, std::size_t n) {
    for (std::size_t i = n; i > 1; --i) std::swap(first[i - 1], first[below(i)]);
  }

 private:
  std::mt19937_64 eng_;
  double spare_ = 0.0;
  bool have_spare_ = false;
};

}  // namespace oitrack::sim
