// Typed fields of a scenario file, for load_scenario and the kinds' loaders
// (sim/kinds/*.cpp): every failure throws ScenarioError("FILE: field 'a.b[2]': what").
// Internal to sim/ (it exposes nlohmann::json).
#pragma once

#include <cmath>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>

#include "sim/scenario.hpp"

namespace crowddrone::sim {

// One file being read; the reader must not outlive `root`.
class ScenarioReader {
 public:
  ScenarioReader(std::string file, const nlohmann::json& root)
      : file_(std::move(file)), root_(root) {}

  /// The whole file (an object).
  const nlohmann::json& root() const { return root_; }

  [[noreturn]] void fail(const std::string& field, const std::string& what) const {
    throw ScenarioError(file_ + ": field '" + field + "': " + what);
  }
  const nlohmann::json& at(const nlohmann::json& obj, const std::string& path,
                           const std::string& key) const {
    const std::string field = path.empty() ? key : path + "." + key;
    if (!obj.is_object()) fail(path, "expected an object");
    auto it = obj.find(key);
    if (it == obj.end()) fail(field, "missing");
    return *it;
  }
  double number(const nlohmann::json& obj, const std::string& path, const std::string& key) const {
    const nlohmann::json& v = at(obj, path, key);
    if (!v.is_number()) fail(join(path, key), "expected a number");
    const double d = v.get<double>();
    if (!std::isfinite(d)) fail(join(path, key), "expected a finite number");
    return d;
  }
  double positive(const nlohmann::json& obj, const std::string& path,
                  const std::string& key) const {
    const double d = number(obj, path, key);
    if (d <= 0) fail(join(path, key), "expected a number > 0");
    return d;
  }
  const nlohmann::json& array(const nlohmann::json& obj, const std::string& path,
                              const std::string& key, std::size_t min_size) const {
    const nlohmann::json& v = at(obj, path, key);
    if (!v.is_array()) fail(join(path, key), "expected an array");
    if (v.size() < min_size)
      fail(join(path, key), "expected at least " + std::to_string(min_size) + " elements");
    return v;
  }
  /// A [lo, hi] pair with lo < hi.
  std::pair<double, double> range(const nlohmann::json& obj, const std::string& path,
                                  const std::string& key) const {
    const nlohmann::json& v = array(obj, path, key, 2);
    const std::string field = join(path, key);
    if (v.size() != 2 || !v[0].is_number() || !v[1].is_number())
      fail(field, "expected [low, high]");
    const double lo = v[0].get<double>(), hi = v[1].get<double>();
    if (!(lo < hi)) fail(field, "expected low < high");
    return {lo, hi};
  }
  Rect rect(const nlohmann::json& obj, const std::string& path, const std::string& key) const {
    const nlohmann::json& r = at(obj, path, key);
    const std::string p = join(path, key);
    auto [x0, x1] = range(r, p, "x");
    auto [y0, y1] = range(r, p, "y");
    return {x0, x1, y0, y1};
  }
  static std::string join(const std::string& path, const std::string& key) {
    return path.empty() ? key : path + "." + key;
  }

 private:
  std::string file_;
  const nlohmann::json& root_;
};

}  // namespace crowddrone::sim
