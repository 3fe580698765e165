#include "data/run_file.hpp"

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "data/instrument_io.hpp"

namespace flume {

namespace fs = std::filesystem;

RunWriter RunWriter::create(const std::string& final_path, const Model& model) {
  RunWriter w;
  w.final_path_ = final_path;
  w.file_ = h5::File::create(partial_path(final_path));
  h5::Group& root = w.file_.root();
  root.attr("format", std::string("flume-twin-run/1"));
  root.attr("status", std::string("running"));
  h5::Group scene = root.group("scene");
  scene.write_text("text", model.scene_text);
  scene.attr("source", model.source);
  h5::Group m = root.group("model");
  m.attr("dt_s", model.dt_s);
  m.attr("contact_duration_min_s", model.contact_duration_min_s);
  m.attr("dt_stability_limit_s", model.dt_stability_limit_s);
  m.attr("settle_steps", model.settle_steps);
  m.attr("run_steps", model.run_steps);
  m.attr("grains", std::int64_t(model.grain_count()));
  m.write("transverse_blockage", model.transverse_blockage);
  std::vector<Vec3> lo, hi;
  std::string names;
  for (const auto& wall : model.walls) lo.push_back(wall.lo), hi.push_back(wall.hi), names += wall.name + "\n";
  h5::Group walls = m.group("walls");
  walls.write("lo_m", lo);
  walls.write("hi_m", hi);
  walls.write_text("names", names);
  root.group("snapshots");
  w.file_.flush();
  return w;
}

RunWriter RunWriter::resume(const std::string& final_path, std::int64_t step) {
  RunWriter w;
  w.final_path_ = final_path;
  w.file_ = h5::File::open(partial_path(final_path), true);
  h5::Group snaps = w.file_.root().open_group("snapshots");
  for (const std::string& name : snaps.children()) {
    if (snaps.open_group(name).attr_int("step") > step) snaps.remove(name);
    else w.next_index_ = std::max<std::int64_t>(w.next_index_, std::stoll(name) + 1);
  }
  w.file_.flush();
  return w;
}

void RunWriter::snapshot(const State& s) {
  char name[16];
  std::snprintf(name, sizeof name, "%06lld", static_cast<long long>(next_index_++));
  h5::Group g = file_.root().open_group("snapshots").group(name);
  g.attr("time_s", s.t_s);
  g.attr("step", s.step);
  g.write("position_m", s.x_m);
  g.write("velocity_m_s", s.velocities_m_s());
  g.write("angular_velocity_rad_s", s.angular_velocities_rad_s());
  g.write("radius_m", s.r_m);
  g.write("id", s.id);
  file_.flush();
}

void RunWriter::finish(const RunSeries& series, const InstrumentSet& instruments, std::uint64_t seed,
                       const RunInfo& info) {
  h5::Group& root = file_.root();
  h5::Group b = root.group("series").group("barrier");
  b.attr("note", std::string("force normal to the barrier face (+x) every step; dynamic leaves out grains "
                             "slower than 0.1 m/s"));
  b.write("time_s", series.barrier_t_s);
  b.write("force_normal_n", series.barrier_normal_n);
  b.write("force_dynamic_n", series.barrier_dynamic_n);
  h5::Group e = root.group("series").group("energy");
  e.write("time_s", series.energy_t_s);
  e.write("translational_j", series.translational_j);
  e.write("rotational_j", series.rotational_j);
  e.write("potential_j", series.potential_j);
  e.write("elastic_j", series.elastic_j);
  e.write("grains_in_domain", series.grains);
  if (!series.truth.names.empty() || !series.cameras.empty()) {
    std::vector<InstrumentRecord> records = emulate(instruments, series.truth, seed);
    for (std::size_t c = 0; c < series.cameras.size(); ++c)
      records.push_back(camera_record(instruments.cameras[c], series.cameras[c]));
    write_instruments(root, instruments.logger, records);
  }
  root.attr("status", info.status);
  root.attr("message", info.message);
  root.attr("wall_s", info.wall_s);
  root.attr("dem_wall_s", info.dem_wall_s);
  root.attr("dem_released_wall_s", info.dem_released_wall_s);
  root.attr("instruments_wall_s", info.instruments_wall_s);
  root.attr("dem_neighbors_wall_s", info.stages.neighbors_s);
  root.attr("dem_pass_wall_s", info.stages.contacts_s);
  root.attr("dem_loads_wall_s", info.stages.loads_s);
  root.attr("dem_steps", info.stages.steps);
  root.attr("rebuilds", info.rebuilds);
  root.attr("threads", std::int64_t(info.threads));
  file_.close();
  std::error_code ec;
  fs::rename(partial_path(final_path_), final_path_, ec);
  if (ec) throw h5::H5Error(final_path_ + ": cannot move the finished run into place: " + ec.message());
  write_xdmf(final_path_);
}

void write_file_atomically(const std::string& path, const std::string& bytes) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << bytes;
    if (!out) throw h5::H5Error(tmp + ": cannot write");
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) throw h5::H5Error(path + ": cannot move into place: " + ec.message());
}

void write_xdmf(const std::string& h5_path) {
  h5::File f = h5::File::open(h5_path, false);
  h5::Group snaps = f.root().open_group("snapshots");
  const std::string file = fs::path(h5_path).filename().string();
  std::ostringstream x;
  x << "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\">\n <Domain>\n"
    << "  <Grid Name=\"grains\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
  for (const std::string& name : snaps.children()) {
    h5::Group g = snaps.open_group(name);
    const std::size_t n = g.read_doubles("radius_m").size();
    const std::string at = file + ":/snapshots/" + name + "/";
    auto item = [&](const char* ds, int width) {
      std::ostringstream d;
      d << "<DataItem Dimensions=\"" << n << (width > 1 ? " 3" : "") << "\" NumberType=\""
        << (std::string(ds) == "id" ? "UInt\" Precision=\"4" : "Float\" Precision=\"8") << "\" Format=\"HDF\">" << at
        << ds << "</DataItem>";
      return d.str();
    };
    x << "   <Grid Name=\"" << name << "\" GridType=\"Uniform\">\n"
      << "    <Time Value=\"" << g.attr_double("time_s") << "\"/>\n"
      << "    <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << n << "\" NodesPerElement=\"1\"/>\n"
      << "    <Geometry GeometryType=\"XYZ\">" << item("position_m", 3) << "</Geometry>\n"
      << "    <Attribute Name=\"velocity_m_s\" AttributeType=\"Vector\" Center=\"Node\">" << item("velocity_m_s", 3)
      << "</Attribute>\n"
      << "    <Attribute Name=\"angular_velocity_rad_s\" AttributeType=\"Vector\" Center=\"Node\">"
      << item("angular_velocity_rad_s", 3) << "</Attribute>\n"
      << "    <Attribute Name=\"radius_m\" AttributeType=\"Scalar\" Center=\"Node\">" << item("radius_m", 1)
      << "</Attribute>\n"
      << "    <Attribute Name=\"id\" AttributeType=\"Scalar\" Center=\"Node\">" << item("id", 1) << "</Attribute>\n"
      << "   </Grid>\n";
  }
  x << "  </Grid>\n </Domain>\n</Xdmf>\n";
  write_file_atomically(fs::path(h5_path).replace_extension(".xmf").string(), x.str());
}

}  // namespace flume
