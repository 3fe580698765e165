#pragma once
// The little JSON the commands print (--json, summary.json): strings escaped, and numbers that
// are not finite written as null.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>

namespace flume {

inline std::string json_string(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\', out += c;
    else if (std::uint8_t(c) < 0x20) {
      char u[8];
      std::snprintf(u, sizeof u, "\\u%04x", unsigned(std::uint8_t(c)));
      out += u;
    } else out += c;
  }
  return out + "\"";
}

inline std::string json_number(double v) {
  if (!std::isfinite(v)) return "null";
  char s[32];
  std::snprintf(s, sizeof s, "%.10g", v);
  return s;
}

}  // namespace flume
