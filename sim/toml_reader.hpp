#pragma once
// Strict reading of TOML tables, shared by the scene (sim/scene.cpp) and the instrument
// declarations (sensors/declarations.cpp). Every failure throws SceneError naming the source,
// the full key and the reason.
#include <toml++/toml.h>

#include <cmath>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "sim/scene.hpp"

namespace flume {

// The top-level tables that declare instruments, in a scene as in a lab test's test.toml.
inline constexpr const char* kInstrumentTables[] = {"logger", "photo", "laser", "load", "sensor", "camera"};

// Parses TOML text; a syntax error names the line and column.
inline toml::table parse_toml(const std::string& text, const std::string& source) {
  try {
    return toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    std::ostringstream os;
    os << "not valid TOML at line " << e.source().begin.line << ", column " << e.source().begin.column << ": "
       << e.description();
    throw SceneError(source, "", os.str());
  }
}

// Reads one TOML table strictly: every key must be known and of the right type, and any key
// left unread at the end is reported as unknown.
class Reader {
 public:
  Reader(const toml::table& t, std::string path, const std::string& source)
      : t_(t), path_(std::move(path)), source_(source) {}

  [[noreturn]] void fail(const std::string& key, const std::string& reason) const {
    throw SceneError(source_, full(key), reason);
  }
  std::string full(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }
  bool has(const std::string& key) const { return t_.contains(key); }

  double number(const std::string& key) {
    const toml::node* n = node(key);
    if (!n) fail(key, "is required");
    return as_number(*n, key);
  }
  std::optional<double> opt_number(const std::string& key) {
    const toml::node* n = node(key);
    if (!n) return std::nullopt;
    return as_number(*n, key);
  }
  double number_or(const std::string& key, double fallback) {
    return opt_number(key).value_or(fallback);
  }
  std::optional<std::string> opt_string(const std::string& key) {
    const toml::node* n = node(key);
    if (!n) return std::nullopt;
    if (!n->is_string()) fail(key, "must be a string");
    return n->value<std::string>().value();
  }
  std::optional<std::int64_t> opt_integer(const std::string& key) {
    const toml::node* n = node(key);
    if (!n) return std::nullopt;
    if (!n->is_integer()) fail(key, "must be an integer");
    return n->value<std::int64_t>().value();
  }
  std::optional<std::vector<double>> opt_numbers(const std::string& key) {
    const toml::node* n = node(key);
    if (!n) return std::nullopt;
    const toml::array* a = n->as_array();
    if (!a) fail(key, "must be an array of numbers");
    std::vector<double> out;
    for (std::size_t i = 0; i < a->size(); ++i)
      out.push_back(as_number(*a->get(i), key + "[" + std::to_string(i) + "]"));
    return out;
  }
  std::optional<std::vector<std::pair<double, double>>> opt_intervals(const std::string& key) {
    const toml::node* n = node(key);
    if (!n) return std::nullopt;
    const toml::array* a = n->as_array();
    if (!a) fail(key, "must be an array of [from, to] pairs");
    std::vector<std::pair<double, double>> out;
    for (std::size_t i = 0; i < a->size(); ++i) {
      const toml::array* p = a->get(i)->as_array();
      std::string k = key + "[" + std::to_string(i) + "]";
      if (!p || p->size() != 2) fail(k, "must be a [from, to] pair of numbers");
      out.emplace_back(as_number(*p->get(0), k + "[0]"), as_number(*p->get(1), k + "[1]"));
    }
    return out;
  }
  // Sub-table access for nested reading.
  const toml::table* opt_table(const std::string& key) {
    const toml::node* n = node(key);
    if (!n) return nullptr;
    if (!n->is_table()) fail(key, "must be a table");
    return n->as_table();
  }
  const toml::array* opt_table_array(const std::string& key) {
    const toml::node* n = node(key);
    if (!n) return nullptr;
    const toml::array* a = n->as_array();
    if (!a || !a->is_array_of_tables()) fail(key, "must be an array of tables ([[" + full(key) + "]])");
    return a;
  }
  // Marks a key as handled elsewhere.
  void accept(const std::string& key) { read_.insert(key); }
  // The keys not read so far.
  std::vector<std::string> unread() const {
    std::vector<std::string> out;
    for (const auto& [k, v] : t_)
      if (!read_.count(std::string(k.str()))) out.emplace_back(k.str());
    return out;
  }
  // Every key not read by now is unknown: a typo must not silently fall back to a default.
  void finish() const {
    for (const auto& [k, v] : t_) {
      std::string key(k.str());
      if (!read_.count(key)) fail(key, "unknown key");
    }
  }

 private:
  const toml::node* node(const std::string& key) {
    read_.insert(key);
    return t_.get(key);
  }
  double as_number(const toml::node& n, const std::string& key) const {
    if (n.is_integer()) return static_cast<double>(n.value<std::int64_t>().value());
    if (n.is_floating_point()) {
      double v = n.value<double>().value();
      if (!std::isfinite(v)) fail(key, "must be a finite number");
      return v;
    }
    fail(key, "must be a number");
  }
  const toml::table& t_;
  std::string path_;
  std::string source_;
  std::set<std::string> read_;
};

inline void require_positive(const Reader& r, const std::string& key, double v) {
  if (!(v > 0)) r.fail(key, "must be positive (got " + std::to_string(v) + ")");
}
inline void require_range(const Reader& r, const std::string& key, double v, double lo, double hi) {
  if (!(v >= lo && v <= hi))
    r.fail(key, "must lie in [" + std::to_string(lo) + ", " + std::to_string(hi) + "] (got " +
                    std::to_string(v) + ")");
}

}  // namespace flume
