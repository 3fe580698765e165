#include "data/instrument_io.hpp"

namespace flume {

void write_instrument(const h5::Group& instruments, const InstrumentRecord& r, const std::string& shared_time) {
  if (instruments.has(r.id)) instruments.remove(r.id);
  h5::Group g = instruments.group(r.id);
  g.attr("kind", r.kind);
  g.attr("unit", r.unit);
  g.attr("column", r.column);
  g.attr("x_m", r.x_m);
  g.attr("y_m", r.y_m);
  g.write_text("declaration", r.declaration);
  if (shared_time.empty()) g.write("time_s", r.time_s);
  else g.link("time_s", shared_time);
  g.write("values", r.values);
  for (const auto& [name, v] : r.derived) g.write(name, v);
  if (r.truth.empty() && r.truth_values.empty()) return;
  h5::Group t = g.group("truth");
  for (const auto& [name, v] : r.truth) t.write(name, v);
  for (const auto& [name, v] : r.truth_values) t.attr(name, v);
}

void write_instruments(h5::Group& parent, const LoggerDecl& logger, const std::vector<InstrumentRecord>& records) {
  h5::Group g = parent.group("instruments");
  g.attr("logger_rate_hz", logger.rate_hz);
  g.attr("release_time_s", logger.release_time_s);
  for (std::size_t k = 0; k < records.size(); ++k) {
    std::string shared;
    for (std::size_t j = 0; j < k && shared.empty(); ++j)
      if (records[j].time_s == records[k].time_s) shared = g.path() + "/" + records[j].id + "/time_s";
    write_instrument(g, records[k], shared);
  }
}

InstrumentRecord read_instrument(const h5::Group& instruments, const std::string& id) {
  const h5::Group g = instruments.open_group(id);
  InstrumentRecord r;
  r.id = id;
  r.kind = g.attr_text("kind");
  r.unit = g.attr_text("unit");
  r.column = g.attr_text("column");
  r.x_m = g.attr_double("x_m");
  r.y_m = g.attr_double("y_m");
  r.declaration = g.read_text("declaration");
  r.time_s = g.read_doubles("time_s");
  r.values = g.read_doubles("values");
  for (const std::string& name : g.children()) {
    if (name == "declaration" || name == "time_s" || name == "values" || name == "truth" || name == "frames") continue;
    r.derived.emplace_back(name, g.read_doubles(name));
  }
  if (g.has("truth")) {
    const h5::Group t = g.open_group("truth");
    for (const std::string& name : t.children()) r.truth.emplace_back(name, t.read_doubles(name));
    for (const std::string& name : t.attr_names()) r.truth_values.emplace_back(name, t.attr_double(name));
  }
  return r;
}

std::vector<InstrumentRecord> read_instruments(const h5::Group& instruments) {
  std::vector<InstrumentRecord> out;
  for (const std::string& id : instruments.children()) out.push_back(read_instrument(instruments, id));
  return out;
}

}  // namespace flume
